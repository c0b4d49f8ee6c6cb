#pragma once
// The standard-view catalogue (resources/views.json): the ASE/SCA views, grouped, each defined
// from landmarks and its guideline omniplane range, with the structures it must (not) show and
// the manoeuvre that reaches it from a neighbouring view (docs/ARCHITECTURE.md §2).

#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace teesim::views {

// Allowed ranges of the probe DOFs other than the omniplane, in ProbeState::toArray() order
// (index 2, the omniplane, is never set: each view has its own omniplane range).
struct DofRanges {
    std::array<std::optional<std::array<double, 2>>, 5> range;
    bool empty() const;
};

// Ranges a view's state keeps relative to another view's state in the same patient.
struct RelativeConstraint {
    std::string viewId;
    DofRanges deltas;
};

struct ViewDefinition {
    std::string id;            // "me_4ch"
    std::string name;          // "ME 4CH"
    std::string title;         // "Mid-oesophageal four-chamber"
    std::string group;         // "mid-oesophageal", "transgastric" or "aortic"
    std::string guideline;     // human-readable guideline summary
    double omniplaneMinDeg = 0, omniplaneMaxDeg = 180;
    std::string from;                           // the neighbouring view the manoeuvre starts at ("" = a starting view)
    std::string manoeuvre;                      // the manoeuvre in words ("omniplane only")
    std::vector<RelativeConstraint> relativeTo; // the manoeuvre's deltas from `from`, then any others
    DofRanges bounds;                           // absolute ranges (e.g. the transgastric views' anteflexion)
    std::map<std::string, double> inPlane;      // landmark -> weight
    std::vector<std::string> sectorCentre;      // landmarks whose mean is kept near the central scan line
    std::string normalAlong;                    // landmark direction the plane normal follows ("" = none)
    std::string inPlaneAxis;                    // landmark direction the plane contains ("" = none)
    std::map<std::string, double> away;         // landmark -> minimum distance from the plane, mm
    std::map<std::string, double> level;        // landmark -> maximum height difference (mm, patient S-I axis) of the transducer
    std::map<std::string, double> near;         // landmark -> maximum distance from the transducer, mm (keeps the probe mid-oesophageal)
    std::vector<std::string> mustShow;          // tissue-table names
    std::vector<std::string> mustNotShow;
    std::vector<std::string> requiresLabels;    // structures the patient must have labelled to reach the view (the stomach for transgastric views)
    double minFraction = 0.002;                 // share of the sector a shown structure covers at least
    std::map<std::string, double> minFractions; // a shown structure's own least share (an area, where a view shows a chamber, not a sliver)
    double maxFraction = 0.01;                  // share an excluded structure may cover at most
    double minFractionOf(const std::string& structure) const {
        const auto it = minFractions.find(structure);
        return it == minFractions.end() ? minFraction : it->second;
    }
    std::string topStructure;                   // structure nearest the transducer

    // Every landmark the view's definition uses.
    std::vector<std::string> landmarks() const;
};

class ViewCatalogue {
public:
    // Loads and validates; throws teesim::Error naming the file, the view and the field.
    static ViewCatalogue load(const std::string& path);
    static const ViewCatalogue& defaultCatalogue();

    // In file order.
    const std::vector<ViewDefinition>& views() const { return m_views; }
    // The groups in display order, and the views of one group in file order.
    const std::vector<std::string>& groups() const { return m_groups; }
    std::vector<const ViewDefinition*> group(const std::string& name) const;
    // Throws teesim::Error for an unknown view, listing the known ones. Accepts the id
    // ("me_4ch") or the name ("ME 4CH", case-insensitive).
    const ViewDefinition& find(const std::string& idOrName) const;
    const ViewDefinition* findOrNull(const std::string& idOrName) const;
    // The structure a label map may fold `name` into ("" if none): the LAA into the LA.
    std::string standInFor(const std::string& name) const;

private:
    std::vector<ViewDefinition> m_views;
    std::vector<std::string> m_groups;
    std::map<std::string, std::string> m_standIns;
};

} // namespace teesim::views
