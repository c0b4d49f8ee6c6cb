#include "anatomy/segmentation_export.h"

#include "anatomy/segmentation_import.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "common/rng.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <functional>
#include <set>

namespace teesim::anatomy {

namespace fs = std::filesystem;

namespace {

constexpr double kVertebraHeightMm = 25.0;  // one vertebra plus its disc, for splitting the spine

// The heart as TotalSegmentator's 'total' task segments it: every cardiac structure.
const std::set<uint8_t>& heartLabels() {
    using namespace labels;
    static const std::set<uint8_t> s = {kAtriumLeft, kAtriumRight, kVentricleLeft, kVentricleRight, kMyocardium, kHeartWall,
                                        kValveMitral, kValveTricuspid, kValveAortic, kAtrialAppendageLeft};
    return s;
}

// Height (z, mm) below which a fraction of a label's voxels lie.
double zQuantile(const LabelVolume& v, uint8_t label, double q) {
    std::vector<int> counts(size_t(v.dims.z()), 0);
    size_t total = 0;
    for (int k = 0; k < v.dims.z(); ++k)
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i)
                if (v.at(i, j, k) == label) {
                    ++counts[size_t(k)];
                    ++total;
                }
    size_t acc = 0;
    for (int k = 0; k < v.dims.z(); ++k) {
        acc += size_t(counts[size_t(k)]);
        if (double(acc) >= q * double(total)) return v.worldOf(0, 0, k).z();
    }
    return v.worldMax().z();
}

using VoxelTest = std::function<bool(uint8_t label, double zMm)>;

// Which voxels each class of a task holds in this patient.
VoxelTest totalClass(const LabelVolume& v, const std::string& name) {
    using namespace labels;
    if (name == "heart") return [](uint8_t l, double) { return heartLabels().count(l) > 0; };
    if (name == "lung_upper_lobe_left" || name == "lung_lower_lobe_left") {
        const double split = zQuantile(v, kLungLeft, 0.5);
        const bool upper = name == "lung_upper_lobe_left";
        return [=](uint8_t l, double z) { return l == kLungLeft && (z >= split) == upper; };
    }
    if (name == "lung_upper_lobe_right" || name == "lung_middle_lobe_right" || name == "lung_lower_lobe_right") {
        const double lo = zQuantile(v, kLungRight, 1.0 / 3.0), hi = zQuantile(v, kLungRight, 2.0 / 3.0);
        const int lobe = name == "lung_lower_lobe_right" ? 0 : name == "lung_middle_lobe_right" ? 1 : 2;
        return [=](uint8_t l, double z) { return l == kLungRight && (z < lo ? 0 : z < hi ? 1 : 2) == lobe; };
    }
    if (name.rfind("vertebrae_T", 0) == 0 || name.rfind("vertebrae_C", 0) == 0) {
        // Bands of one vertebra's height up from the spine's lowest voxel: T12, T11, ... T1, C7, ... C1.
        const bool cervical = name[10] == 'C';
        const int n = std::stoi(name.substr(11));
        const int band = cervical ? 12 + (7 - n) : 12 - n;
        const double bottom = zQuantile(v, kSpine, 0.0);
        const double lo = bottom + band * kVertebraHeightMm, hi = lo + kVertebraHeightMm;
        return [=](uint8_t l, double z) { return l == kSpine && z >= lo - 1e-6 && z < hi - 1e-6; };
    }
    const int label = projectLabelOfStructure(name);
    if (label < 0 || label == kLungLeft || label == kLungRight || label == kSpine)
        return [](uint8_t, double) { return false; };  // a structure these patients do not have
    return [label](uint8_t l, double) { return l == label; };
}

VoxelTest heartChambersClass(const std::string& name) {
    using namespace labels;
    // TotalSegmentator's LA includes the appendage; the 'total' task's atrial_appendage_left
    // takes it back on import (it ranks above the chambers).
    if (name == "heart_atrium_left") return [](uint8_t l, double) { return l == kAtriumLeft || l == kAtrialAppendageLeft; };
    const int label = projectLabelOfStructure(name);
    return [label](uint8_t l, double) { return l == label; };
}

void writeMask(const LabelVolume& v, const std::string& path, const VoxelTest& in, const NiftiWriteOptions& w) {
    LabelVolume mask(v.dims, v.spacingMm, v.originMm, 0);
    for (int k = 0; k < v.dims.z(); ++k) {
        const double z = v.worldOf(0, 0, k).z();
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i)
                if (in(v.at(i, j, k), z)) mask.at(i, j, k) = 1;
    }
    writeNiftiLabels(path, mask, w);
}

} // namespace

std::vector<std::string> exportTotalSegmentator(const LabelVolume& volume, const std::string& dir,
                                                const TotalSegmentatorExportOptions& options) {
    NiftiWriteOptions w;
    w.orientation = options.orientation;
    w.description = "";  // masks, not this project's label maps
    std::vector<std::string> folders;
    auto folder = [&](const std::string& name) {
        const fs::path p = fs::path(dir) / name;
        std::error_code ec;
        fs::create_directories(p, ec);
        if (ec) throw Error(p.string() + ": cannot create folder (" + ec.message() + ")");
        folders.push_back(p.string());
        return p;
    };
    const fs::path total = folder("total");
    for (const auto& [id, name] : ClassMap::load("total").classes)
        writeMask(volume, (total / (name + ".nii.gz")).string(), totalClass(volume, name), w);
    const fs::path hc = folder("heartchambers_highres");
    for (const auto& [id, name] : ClassMap::load("heartchambers_highres").classes)
        writeMask(volume, (hc / (name + ".nii.gz")).string(), heartChambersClass(name), w);
    if (options.extras) {
        using namespace labels;
        const fs::path ex = folder("tee_extras");
        for (uint8_t l : {kSoftTissue, kHeartWall, kValveMitral, kValveTricuspid, kValveAortic, kDiaphragm})
            writeMask(volume, (ex / (TissueTable::defaultTable()[l].name + ".nii.gz")).string(),
                      [l](uint8_t x, double) { return x == l; }, w);
    }
    return folders;
}

std::vector<int16_t> syntheticCt(const LabelVolume& volume, uint64_t seed) {
    const TissueTable& table = TissueTable::defaultTable();
    std::array<double, 256> hu{};
    for (int l = 0; l < 256; ++l) hu[size_t(l)] = table[l].typicalHu;
    Rng rng(seed);
    std::vector<int16_t> out(volume.voxelCount());
    for (size_t i = 0; i < out.size(); ++i)
        out[i] = int16_t(std::clamp(std::lround(hu[volume.voxels[i]] + kSyntheticCtNoiseHu * rng.normal()), -1024l, 3071l));
    return out;
}

} // namespace teesim::anatomy
