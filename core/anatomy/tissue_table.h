#pragma once
// The label table: label IDs, names and acoustic parameters, loaded from
// resources/tissues.json (one table for the phantom, the simulator and the overlays).

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace teesim::anatomy {

// Label IDs of the default table (resources/tissues.json). Names follow TotalSegmentator v2.
namespace labels {
constexpr uint8_t kBackground = 0;
constexpr uint8_t kSoftTissue = 1;
constexpr uint8_t kEsophagus = 2;
constexpr uint8_t kAtriumLeft = 3;
constexpr uint8_t kAtriumRight = 4;
constexpr uint8_t kVentricleLeft = 5;
constexpr uint8_t kVentricleRight = 6;
constexpr uint8_t kMyocardium = 7;
constexpr uint8_t kHeartWall = 8;
constexpr uint8_t kAorta = 9;
constexpr uint8_t kPulmonaryArtery = 10;
constexpr uint8_t kValveMitral = 11;
constexpr uint8_t kValveTricuspid = 12;
constexpr uint8_t kValveAortic = 13;
constexpr uint8_t kAtrialAppendageLeft = 14;
constexpr uint8_t kLungLeft = 15;
constexpr uint8_t kLungRight = 16;
constexpr uint8_t kSpine = 17;
constexpr uint8_t kSuperiorVenaCava = 18;
constexpr uint8_t kInferiorVenaCava = 19;
constexpr uint8_t kStomach = 20;
constexpr uint8_t kLiver = 21;
constexpr uint8_t kDiaphragm = 22;
constexpr int kCount = 23;
} // namespace labels

struct TissueProperties {
    int id = 0;
    std::string name;              // machine name, e.g. "heart_atrium_left"
    std::string display;           // human name, e.g. "Left atrium"
    double attenuationDbPerCmMhz = 0.5;
    double impedanceMRayl = 1.6;
    double scatterMean = 0.5;      // mu0: mean scatterer amplitude
    double scatterDensity = 0.5;   // mu1: fraction of cells holding a scatterer
    double scatterSpread = 0.1;    // sigma0: spread of scatterer amplitudes
    double typicalHu = 40.0;       // typical CT number (HU, non-contrast): synthetic CTs, the echo model's reference
    std::array<uint8_t, 3> colour{128, 128, 128}; // overlay colour, RGB
};

class TissueTable {
public:
    // Loads and validates a table; throws teesim::Error naming the file and the bad entry.
    static TissueTable load(const std::string& path);
    // The table in resources/tissues.json, loaded once.
    static const TissueTable& defaultTable();

    bool has(int id) const { return id >= 0 && id < 256 && m_index[id] >= 0; }
    // Properties of a label; unknown labels map to soft tissue.
    const TissueProperties& operator[](int id) const;
    // The id of a name, or -1.
    int idOf(const std::string& name) const;
    const std::vector<TissueProperties>& entries() const { return m_entries; }

private:
    std::vector<TissueProperties> m_entries;
    std::array<int, 256> m_index{};
};

} // namespace teesim::anatomy
