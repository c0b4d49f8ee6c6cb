#pragma once
// The standard-view catalogue (resources/views.json): each view defined from landmarks and
// the guideline omniplane range, with the structures it must (not) show.

#include <map>
#include <string>
#include <vector>

namespace teesim::views {

struct ViewDefinition {
    std::string id;            // "me_4ch"
    std::string name;          // "ME 4CH"
    std::string title;         // "Mid-oesophageal four-chamber"
    std::string guideline;     // human-readable guideline summary
    double omniplaneMinDeg = 0, omniplaneMaxDeg = 180;
    std::map<std::string, double> inPlane;      // landmark -> weight
    std::vector<std::string> sectorCentre;      // landmarks whose mean is kept near the central scan line
    std::string normalAlong;                    // landmark direction the plane normal follows ("" = none)
    std::map<std::string, double> away;         // landmark -> minimum distance from the plane, mm
    std::map<std::string, double> level;        // landmark -> maximum height difference (mm, patient S-I axis) of the transducer
    std::map<std::string, double> near;         // landmark -> maximum distance from the transducer, mm (keeps the probe mid-oesophageal)
    std::vector<std::string> mustShow;          // tissue-table names
    std::vector<std::string> mustNotShow;
    double minFraction = 0.002;                 // share of the sector a shown structure covers at least
    double maxFraction = 0.01;                  // share an excluded structure may cover at most
    std::string topStructure;                   // structure nearest the transducer
};

class ViewCatalogue {
public:
    // Loads and validates; throws teesim::Error naming the file, the view and the field.
    static ViewCatalogue load(const std::string& path);
    static const ViewCatalogue& defaultCatalogue();

    const std::vector<ViewDefinition>& views() const { return m_views; }
    // Throws teesim::Error for an unknown view, listing the known ones. Accepts the id
    // ("me_4ch") or the name ("ME 4CH", case-insensitive).
    const ViewDefinition& find(const std::string& idOrName) const;

private:
    std::vector<ViewDefinition> m_views;
};

} // namespace teesim::views
