#include "anatomy/segmentation_import.h"

#include "anatomy/dicom_io.h"
#include "anatomy/segmentation_internal.h"
#include "anatomy/nifti_io.h"
#include "anatomy/patient.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "common/json_util.h"
#include "common/memory.h"
#include "common/resources.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <memory>
#include <set>
#include <sstream>

namespace teesim::anatomy {

namespace fs = std::filesystem;
using namespace import_detail;

// ---------------------------------------------------------------- class maps

ClassMap ClassMap::parse(const std::string& text, const std::string& context) {
    Json j;
    try {
        j = Json::parse(text);
    } catch (const Json::exception& e) {
        throw Error(context + ": not a class map (JSON parse error: " + e.what() + ")");
    }
    if (!j.is_object()) throw Error(context + ": a class map is a JSON object {\"1\": \"name\", ...}");
    const Json* classes = &j;
    if (j.contains("format")) {
        if (j["format"] != "tee-class-map") throw Error(context + ": field 'format' must be \"tee-class-map\"");
        if (!j.contains("classes") || !j["classes"].is_object()) throw Error(context + ": field 'classes' must be an object {\"1\": \"name\", ...}");
        classes = &j["classes"];
    }
    ClassMap map;
    map.name = context;
    std::set<std::string> names;
    for (auto it = classes->begin(); it != classes->end(); ++it) {
        const std::string& key = it.key();
        char* end = nullptr;
        errno = 0;
        const long id = std::strtol(key.c_str(), &end, 10);
        if (key.empty() || *end != '\0' || errno != 0 || id < 1 || id > 65535)
            throw Error(context + ": class id '" + key + "' is not an integer in 1..65535");
        if (!it.value().is_string() || it.value().get<std::string>().empty())
            throw Error(context + ": class " + key + " must name a structure (a non-empty string)");
        const std::string name = it.value().get<std::string>();
        if (map.classes.count(int(id))) throw Error(context + ": class id " + key + " appears twice");
        if (!names.insert(name).second) throw Error(context + ": structure '" + name + "' is given two class ids");
        map.classes[int(id)] = name;
    }
    if (map.classes.empty()) throw Error(context + ": the class map names no classes");
    return map;
}

ClassMap ClassMap::load(const std::string& nameOrPath) {
    const bool builtin = nameOrPath == "total" || nameOrPath == "heartchambers_highres";
    const std::string path = builtin ? resourcePath("class_maps/" + nameOrPath + ".json") : nameOrPath;
    if (!builtin && !fs::is_regular_file(path))
        throw Error(path + ": no such class map (give total, heartchambers_highres or a JSON file {\"1\": \"name\", ...})");
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    if (!in && !in.eof()) throw Error(path + ": cannot read");
    ClassMap map = parse(ss.str(), path);
    map.name = builtin ? nameOrPath : path;
    return map;
}

// ---------------------------------------------------------------- structure names

namespace {

constexpr double kMinStructureMl = 1.0;        // a structure smaller than this counts as absent
constexpr size_t kMaxListedOrigins = 3;        // files named per structure in its origin; more are counted
constexpr double kMinOesophagusSpanMm = 80.0;  // head-to-foot extent of a real oesophagus label
constexpr double kMinCtCoverage = 0.5;         // the CT must cover this fraction of the labelled voxels
constexpr int kCtMinHu = -1024, kCtMaxHu = 3071;

bool startsWith(const std::string& s, const char* p) { return s.rfind(p, 0) == 0; }
bool endsWith(const std::string& s, const std::string& e) {
    return s.size() >= e.size() && s.compare(s.size() - e.size(), e.size(), e) == 0;
}

std::string stemOf(const std::string& file) {
    for (const char* ext : {".nii.gz", ".nii"})
        if (endsWith(file, ext)) return file.substr(0, file.size() - std::string(ext).size());
    return file;
}

} // namespace

const std::string& import_detail::nameOfLabel(int label) {
    static const std::string heart = "heart";
    return label == kHeartRemainder ? heart : TissueTable::defaultTable()[label].name;
}

namespace {

// The TotalSegmentator task that gives a required structure, for the messages.
std::string taskHint(uint8_t label) {
    switch (label) {
        case labels::kEsophagus: return "task 'total': esophagus.nii.gz";
        case labels::kAorta: return "task 'total' or 'heartchambers_highres': aorta.nii.gz";
        default: return "task 'heartchambers_highres': " + nameOfLabel(label) + ".nii.gz";
    }
}

constexpr const char* kSegmentCommands =
    "TotalSegmentator -i CT.nii.gz -o seg_total && TotalSegmentator -i CT.nii.gz -o seg_heart --task heartchambers_highres";

} // namespace

int projectLabelOfStructure(const std::string& name) {
    if (name == "heart") return kHeartRemainder;
    if (name == "background") return -1;
    if (startsWith(name, "lung_") && (endsWith(name, "_left") || name == "lung_left")) return labels::kLungLeft;
    if (startsWith(name, "lung_") && (endsWith(name, "_right") || name == "lung_right")) return labels::kLungRight;
    if (name == "vertebrae" || startsWith(name, "vertebrae_C") || startsWith(name, "vertebrae_T") ||
        startsWith(name, "vertebrae_L") || startsWith(name, "vertebrae_S"))
        return labels::kSpine;
    const int id = TissueTable::defaultTable().idOf(name);
    return id >= 1 && id < labels::kCount ? id : -1;
}

const std::vector<std::vector<uint8_t>>& overlapPriority() {
    using namespace labels;
    static const std::vector<std::vector<uint8_t>> groups = {
        {kValveAortic, kValveMitral, kValveTricuspid},
        {kAtrialAppendageLeft},
        {kAtriumLeft, kVentricleLeft, kAtriumRight, kVentricleRight},
        {kMyocardium},
        {kAorta, kPulmonaryArtery, kSuperiorVenaCava, kInferiorVenaCava, kEsophagus},
        {kHeartWall},
        {kHeartRemainder},
        {kSpine},
        {kStomach, kLiver, kDiaphragm},
        {kLungLeft, kLungRight},
        {kSoftTissue},
    };
    return groups;
}

void ImportOptions::validate() const {
    if (paths.empty() && ctPath.empty()) throw Error("import: no label map or mask folder given");
    if (!(voxelMm >= 0.5 && voxelMm <= 4.0)) throw Error("import: voxel size must be in [0.5, 4] mm");
}

namespace {

// Rank (higher wins) and rank group of every label, from overlapPriority().
struct Ranks {
    std::array<uint8_t, 256> rank{};
    std::array<int8_t, 256> group{};
    Ranks() {
        group.fill(-1);
        const auto& g = overlapPriority();
        uint8_t r = 250;
        for (size_t i = 0; i < g.size(); ++i)
            for (uint8_t l : g[i]) {
                rank[l] = r--;
                group[l] = int8_t(i);
            }
    }
};
const Ranks& ranks() {
    static const Ranks r;
    return r;
}

// The target grid: axis-aligned RAS, isotropic, covering the reference image's voxel centres.
LabelVolume gridCovering(const NiftiImage& ref, double voxelMm) {
    Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
    for (int c = 0; c < 8; ++c) {
        const Eigen::Vector4d idx((c & 1) ? ref.dims.x() - 1 : 0, (c & 2) ? ref.dims.y() - 1 : 0, (c & 4) ? ref.dims.z() - 1 : 0, 1);
        const Eigen::Vector4d w = ref.worldFromIndex * idx;
        lo = lo.cwiseMin(w.head<3>());
        hi = hi.cwiseMax(w.head<3>());
    }
    Vec3i dims;
    double voxels = 1;
    for (int a = 0; a < 3; ++a) {
        const double n = std::floor((hi[a] - lo[a]) / voxelMm + 1e-6) + 1;
        voxels *= n;
        if (!(n >= 1 && voxels <= double(kMaxNiftiVoxels))) {
            std::ostringstream o;
            o << ref.path << ": the image spans " << (hi - lo).transpose() << " mm, more than " << kMaxNiftiVoxels << " voxels of "
              << voxelMm << " mm (is its voxel size right?)";
            throw Error(o.str());
        }
        dims[a] = int(n);
    }
    requireMemory(ref.path, uint64_t(voxels) * 4, "to resample this image");
    return LabelVolume(dims, Vec3::Constant(voxelMm), lo, 0);
}

bool sameGrid(const NiftiImage& a, const NiftiImage& b) {
    return a.dims == b.dims && (a.worldFromIndex - b.worldFromIndex).cwiseAbs().maxCoeff() < 1e-3;
}

std::string gridText(const NiftiImage& img) {
    std::ostringstream o;
    o << img.dims.x() << "x" << img.dims.y() << "x" << img.dims.z() << " voxels of " << std::setprecision(3)
      << img.worldFromIndex.block<3, 1>(0, 0).norm() << " x " << img.worldFromIndex.block<3, 1>(0, 1).norm() << " x "
      << img.worldFromIndex.block<3, 1>(0, 2).norm() << " mm";
    return o.str();
}

// Calls f(targetIndex, sourceIndex) for every target voxel whose centre falls inside the
// source image (nearest source voxel).
template <class F>
void forEachResampled(const LabelVolume& grid, const NiftiImage& src, F&& f) {
    const Eigen::Matrix4d indexFromWorld = src.worldFromIndex.inverse();
    const Eigen::Vector3d di = indexFromWorld.block<3, 1>(0, 0) * grid.spacingMm.x();
    const Eigen::Vector3d dj = indexFromWorld.block<3, 1>(0, 1) * grid.spacingMm.y();
    const Eigen::Vector3d dk = indexFromWorld.block<3, 1>(0, 2) * grid.spacingMm.z();
    const Eigen::Vector3d base = (indexFromWorld * Eigen::Vector4d(grid.originMm.x(), grid.originMm.y(), grid.originMm.z(), 1)).head<3>();
    const Vec3i& sd = src.dims;
    size_t t = 0;
    for (int k = 0; k < grid.dims.z(); ++k)
        for (int j = 0; j < grid.dims.y(); ++j) {
            const Eigen::Vector3d row = base + double(j) * dj + double(k) * dk;
            for (int i = 0; i < grid.dims.x(); ++i, ++t) {
                const Eigen::Vector3d s = row + double(i) * di;
                const long x = std::lround(s.x()), y = std::lround(s.y()), z = std::lround(s.z());
                if (x < 0 || y < 0 || z < 0 || x >= sd.x() || y >= sd.y() || z >= sd.z()) continue;
                f(t, (size_t(z) * sd.y() + size_t(y)) * sd.x() + size_t(x));
            }
        }
}

// One input image and what its values mean.
struct Input {
    std::string path;
    std::string shortName;       // file name (masks) or path (multilabel)
    bool mask = false;           // a single-structure mask (nonzero = the structure)
    int maskLabel = -1;          // its label
    std::map<int, std::string> classNames;  // multilabel: value -> structure name
};

// Paints the inputs onto the grid by priority and checks the overlaps.
class Painter {
public:
    explicit Painter(LabelVolume& grid) : m_grid(grid), m_rank(grid.voxelCount(), 0) {}

    // lut[value] = label (or -1); origin[label] names where the label comes from. Returns how
    // many grid voxels each label covered.
    std::array<size_t, 256> paint(const NiftiImage& img, const std::vector<int>& lut, const std::array<std::string, 256>& origin,
                                  std::map<int, std::string>& originOf) {
        const Ranks& R = ranks();
        std::array<size_t, 256> counts{};
        forEachResampled(m_grid, img, [&](size_t t, size_t s) {
            const int iv = int(img.values[s]);
            if (iv <= 0 || size_t(iv) >= lut.size() || lut[size_t(iv)] < 0) return;
            const uint8_t l = uint8_t(lut[size_t(iv)]);
            ++counts[l];
            uint8_t& cur = m_grid.voxels[t];
            if (cur != 0 && cur != l && R.group[cur] == R.group[l]) ++m_overlap[{std::min(cur, l), std::max(cur, l)}];
            if (cur == 0 || R.rank[l] > m_rank[t]) {
                cur = l;
                m_rank[t] = R.rank[l];
            }
        });
        for (size_t l = 0; l < 256; ++l) {
            if (!counts[l]) continue;
            m_count[l] += counts[l];
            m_files[l].push_back(origin[l]);
            std::string& o = originOf[int(l)];
            // Many files of one structure (vertebrae, lobes) are counted, not listed.
            if (m_fileCount[l] < kMaxListedOrigins) o += (o.empty() ? "" : ", ") + origin[l];
            else if (m_fileCount[l] == kMaxListedOrigins) o += ", ...";
            ++m_fileCount[l];
        }
        return counts;
    }

    // Same-rank overlaps beyond kMaxSameRankOverlap of the smaller structure.
    void checkOverlaps() const {
        for (const auto& [pair, n] : m_overlap) {
            const size_t smaller = std::min(m_count[pair.first], m_count[pair.second]);
            if (double(n) <= kMaxSameRankOverlap * double(smaller)) continue;
            std::ostringstream o;
            o << m_files[pair.first].front() << " and " << m_files[pair.second].front() << ": " << nameOfLabel(pair.first) << " and "
              << nameOfLabel(pair.second) << " overlap in " << n << " voxels (" << std::lround(100.0 * double(n) / double(smaller))
              << "% of the smaller); the priority cannot settle which structure these voxels are";
            throw Error(o.str());
        }
    }
    size_t count(uint8_t l) const { return m_count[l]; }
    // Appends "(N files)" where more files gave one structure than its origin lists.
    void countFiles(std::map<int, std::string>& originOf) const {
        for (size_t l = 0; l < 256; ++l)
            if (m_fileCount[l] > kMaxListedOrigins) originOf[int(l)] += " (" + std::to_string(m_fileCount[l]) + " files)";
    }

private:
    LabelVolume& m_grid;
    std::vector<uint8_t> m_rank;
    std::map<std::pair<uint8_t, uint8_t>, size_t> m_overlap;
    std::array<size_t, 256> m_count{};
    std::array<size_t, 256> m_fileCount{};
    std::array<std::vector<std::string>, 256> m_files;
};

// ---------------------------------------------------------------- this project's label maps

std::string labelList(const std::array<size_t, 256>& hist, size_t maxShown = 14) {
    std::string s;
    size_t shown = 0, total = 0;
    for (int l = 1; l < 256; ++l)
        if (hist[size_t(l)]) ++total;
    for (int l = 1; l < 256 && shown < maxShown; ++l)
        if (hist[size_t(l)]) {
            s += (shown ? ", " : "") + std::to_string(l);
            ++shown;
        }
    if (total > shown) s += ", ... (" + std::to_string(total) + " labels)";
    return s;
}

// Refuses what is not a label map: a CT, a single mask, another tool's labels.
void classifySingleFile(const NiftiImage& img) {
    const std::string& path = img.path;
    float lo = 1e30f, hi = -1e30f;
    bool fractional = false;
    for (float v : img.values) {
        lo = std::min(lo, v);
        hi = std::max(hi, v);
        if (v != std::floor(v)) fractional = true;
    }
    if (lo < 0 || hi > 255 || fractional) {
        std::ostringstream o;
        o << path << ": this looks like a CT or other intensity image (values " << lo << " to " << hi
          << "), not a label map; segment it first (" << kSegmentCommands << "), then give --nifti seg_total,seg_heart --ct " << path;
        throw Error(o.str());
    }
    if (img.description == kLabelMapDescription) return;
    std::array<size_t, 256> hist{};
    for (float v : img.values) ++hist[size_t(v)];
    size_t present = 0;
    for (int l = 1; l < 256; ++l) present += hist[size_t(l)] ? 1 : 0;
    if (present <= 1)
        throw Error(path + ": holds a single binary mask (values 0 and " + std::to_string(hi > 0 ? int(hi) : 1) +
                    "), not a label map; give the TotalSegmentator output folders (" + kSegmentCommands +
                    ", then --nifti seg_total,seg_heart)");
    // Without this project's mark the values must fit its table and look like its anatomy.
    const TissueTable& table = TissueTable::defaultTable();
    bool fits = true;
    for (int l = 1; l < 256; ++l)
        if (hist[size_t(l)] && (!table.has(l) || l >= labels::kCount)) fits = false;
    const double voxelMl = std::abs(img.worldFromIndex.block<3, 3>(0, 0).determinant()) / 1000.0;
    for (uint8_t l : requiredStructures())
        if (double(hist[l]) * voxelMl < kMinStructureMl) fits = false;
    if (fits) {
        // The oesophagus (label 2) runs head to foot through the whole thorax.
        double zLo = 1e300, zHi = -1e300;
        size_t n = 0;
        for (int k = 0; k < img.dims.z(); ++k)
            for (int j = 0; j < img.dims.y(); ++j)
                for (int i = 0; i < img.dims.x(); ++i, ++n)
                    if (img.values[n] == labels::kEsophagus) {
                        const double z = (img.worldFromIndex * Eigen::Vector4d(i, j, k, 1)).z();
                        zLo = std::min(zLo, z);
                        zHi = std::max(zHi, z);
                    }
        fits = zHi - zLo >= kMinOesophagusSpanMm;
    }
    if (!fits)
        throw Error(path + ": its labels (" + labelList(hist) +
                    ") do not match this project's label table (resources/tissues.json), and reading them with it would misread "
                    "the anatomy; give the class map of the tool that wrote it (--labels total, --labels heartchambers_highres "
                    "or --labels MAP.json with {\"1\": \"name\", ...}), or TotalSegmentator's mask folders instead");
}

std::string joinPaths(const std::vector<std::string>& paths) {
    std::string s;
    for (const auto& p : paths) s += (s.empty() ? "" : ",") + p;
    return s;
}

std::vector<std::string> splitList(const std::string& text) {
    std::vector<std::string> items;
    std::stringstream ss(text);
    for (std::string item; std::getline(ss, item, ',');)
        if (!item.empty()) items.push_back(item);
    return items;
}

// The NIfTI files of a mask folder and of its task subfolders.
std::vector<fs::path> maskFilesIn(const fs::path& dir) {
    auto list = [](const fs::path& d) {
        std::vector<fs::path> files;
        for (const auto& e : fs::directory_iterator(d))
            if (e.is_regular_file() && (endsWith(e.path().string(), ".nii.gz") || endsWith(e.path().string(), ".nii")) &&
                e.path().filename().string()[0] != '.')
                files.push_back(e.path());
        std::sort(files.begin(), files.end());
        return files;
    };
    // The folder's own masks, and those of its task subfolders (one level).
    std::vector<fs::path> files = list(dir);
    std::vector<fs::path> subs;
    for (const auto& e : fs::directory_iterator(dir))
        if (e.is_directory()) subs.push_back(e.path());
    std::sort(subs.begin(), subs.end());
    for (const auto& s : subs)
        for (const auto& f : list(s)) files.push_back(f);
    if (files.empty())
        throw Error(dir.string() + ": no NIfTI masks in this folder (a TotalSegmentator output folder holds one .nii.gz per structure)");
    return files;
}

// ---------------------------------------------------------------- the CT

void attachCt(const std::string& ctPath, const NiftiImage* labelGridSource, ImportedSegmentation& out) {
    const NiftiImage ct = fs::is_directory(ctPath) ? readDicomSeries(ctPath) : readNiftiImage(ctPath);
    if (labelGridSource && !sameGrid(ct, *labelGridSource))
        out.warnings.push_back(ctPath + ": the CT's grid (" + gridText(ct) + ") differs from the labels' (" + gridText(*labelGridSource) +
                               "); resampled onto the labels' grid");
    out.huVoxels.assign(out.volume.voxelCount(), int16_t(kCtMinHu));
    std::vector<uint8_t> covered(out.volume.voxelCount(), 0);
    forEachResampled(out.volume, ct, [&](size_t t, size_t s) {
        const float hu = ct.values[s];
        out.huVoxels[t] = int16_t(std::clamp(std::isfinite(hu) ? std::lround(hu) : long(kCtMinHu), long(kCtMinHu), long(kCtMaxHu)));
        covered[t] = 1;
    });
    size_t labelled = 0, inside = 0;
    for (size_t i = 0; i < covered.size(); ++i)
        if (out.volume.voxels[i] > labels::kSoftTissue) {
            ++labelled;
            inside += covered[i];
        }
    if (labelled == 0 || double(inside) < kMinCtCoverage * double(labelled))
        throw Error(ctPath + ": the CT covers " + std::to_string(labelled ? 100 * inside / labelled : 0) +
                    "% of the segmentation's structures; it is not the scan they were segmented from");
    out.sources.push_back({0, "CT intensities: " + ctPath});
}

void collectSources(ImportedSegmentation& out, const std::map<int, std::string>& originOf) {
    const auto hist = out.volume.histogram();
    std::vector<StructureSource> ct;
    for (auto& s : out.sources)
        if (s.label == 0) ct.push_back(s);
    out.sources.clear();
    for (int l = 1; l < 256; ++l) {
        if (!hist[size_t(l)]) continue;
        auto it = originOf.find(l);
        out.sources.push_back({uint8_t(l), it != originOf.end() ? it->second : "label " + std::to_string(l)});
    }
    for (auto& s : ct) out.sources.push_back(s);
}

ImportedSegmentation importProjectMap(const std::string& path, const ImportOptions& options) {
    ImportedSegmentation out;
    NiftiImage img = readNiftiImage(path);
    classifySingleFile(img);
    out.volume = labelsFromImage(img);
    out.landmarks = readLandmarkSidecar(path);
    out.format = "label map (this project's label table)";
    std::map<int, std::string> origins;
    const std::string file = fs::path(path).filename().string();
    for (int l = 1; l < 256; ++l) origins[l] = "label " + std::to_string(l) + " of " + file;
    collectSources(out, origins);
    if (!options.ctPath.empty()) {
        img.values.clear();
        attachCt(options.ctPath, &img, out);
    }
    return out;
}

// The inputs the paths give: each folder's masks named after a structure the trainer uses (the
// other names go to `notUsed`), each multilabel file with its class map. `format`: what they are.
std::vector<Input> gatherInputs(const ImportOptions& options, const std::vector<std::string>& labelMaps, std::string& format,
                                std::vector<std::string>& notUsed) {
    std::vector<Input> inputs;
    size_t fileIndex = 0;
    for (const auto& p : options.paths) {
        if (!fs::exists(p)) throw Error(p + ": no such file or folder");
        if (fs::is_directory(p)) {
            for (const fs::path& f : maskFilesIn(p)) {
                const std::string name = stemOf(f.filename().string());
                const int label = projectLabelOfStructure(name);
                if (label < 0) {
                    notUsed.push_back(name);
                    continue;
                }
                Input in;
                in.path = f.string();
                in.shortName = (f.parent_path().filename() / f.filename()).string();
                in.mask = true;
                in.maskLabel = label;
                inputs.push_back(in);
            }
        } else {
            const ClassMap map = ClassMap::load(labelMaps.size() == 1 ? labelMaps[0] : labelMaps[fileIndex]);
            ++fileIndex;
            Input in;
            in.path = p;
            in.shortName = fs::path(p).filename().string();
            in.classNames = map.classes;
            inputs.push_back(in);
            format = "multilabel map (class map " + map.name + ")";
        }
    }
    if (inputs.empty())
        throw Error(joinPaths(options.paths) + ": none of its files is named after a structure the trainer uses (" +
                    "esophagus.nii.gz, heart_atrium_left.nii.gz, aorta.nii.gz, ...): is this a TotalSegmentator output folder?");
    if (format.empty()) format = "TotalSegmentator mask folder(s)";
    return inputs;
}

// The inputs painted onto one grid. Not moved once painting starts: the painter refers to the grid.
struct Painting {
    std::optional<NiftiImage> reference;  // the first input's header: the grid covers it
    std::optional<LabelVolume> grid;
    std::unique_ptr<Painter> painter;
    std::map<int, std::string> originOf;
    std::set<std::string> gridsSeen;
    std::optional<NiftiImage> firstNoOrientationHeader;
    std::vector<std::string> emptyRequired, emptyOptional;
};

// A mask: 0 and one other value, the structure.
void paintMask(const Input& in, const NiftiImage& img, Painting& p) {
    std::vector<int> lut;
    float other = 0;
    for (float v : img.values) {
        if (v == 0) continue;
        if (other == 0) other = v;
        else if (v != other)
            throw Error(in.path + ": not a mask (it holds several nonzero values, e.g. " + std::to_string(int(other)) + " and " +
                        std::to_string(int(v)) + "); a multilabel map needs --labels");
    }
    if (other != 0) {
        if (other < 0 || other != std::floor(other) || other > 65535) throw Error(in.path + ": not a mask (value " + std::to_string(other) + ")");
        lut.assign(size_t(other) + 1, -1);
        lut[size_t(other)] = in.maskLabel;
    }
    std::array<std::string, 256> origin;
    origin[size_t(in.maskLabel)] = "file " + in.shortName;
    const size_t used = other != 0 ? p.painter->paint(img, lut, origin, p.originOf)[size_t(in.maskLabel)] : 0;
    if (used == 0) {
        const bool required = std::count(requiredStructures().begin(), requiredStructures().end(), uint8_t(in.maskLabel)) > 0;
        if (required) p.emptyRequired.push_back(in.path);
        else p.emptyOptional.push_back(in.shortName);
    }
}

// A multilabel map: class ids, each named by the class map `mapName`.
void paintMultilabel(const Input& in, const NiftiImage& img, const std::string& mapName, Painting& p) {
    std::vector<int> lut;
    int maxValue = 0;
    std::set<int> unknown;
    for (float v : img.values) {
        if (v < 0 || v != std::floor(v) || v > 65535)
            throw Error(in.path + ": value " + std::to_string(v) + " is not a class id (a multilabel map holds integers 0..65535)");
        const int iv = int(v);
        maxValue = std::max(maxValue, iv);
        if (iv > 0 && !in.classNames.count(iv)) unknown.insert(iv);
    }
    if (!unknown.empty()) {
        std::string list;
        for (int u : unknown) list += (list.empty() ? "" : ", ") + std::to_string(u);
        throw Error(in.path + ": label(s) " + list + " are not in the class map " + mapName +
                    " (is it the map of the task that wrote this file?)");
    }
    lut.assign(size_t(maxValue) + 1, -1);
    std::array<std::string, 256> ids, names;
    for (const auto& [id, name] : in.classNames) {
        if (id > maxValue) continue;
        const int l = projectLabelOfStructure(name);
        lut[size_t(id)] = l;
        if (l < 0) continue;
        ids[size_t(l)] += (ids[size_t(l)].empty() ? "" : ", ") + std::to_string(id);
        names[size_t(l)] += (names[size_t(l)].empty() ? "" : ", ") + name;
    }
    std::array<std::string, 256> origin;
    for (size_t l = 0; l < 256; ++l)
        if (!ids[l].empty())
            origin[l] = (ids[l].find(',') == std::string::npos ? "label " : "labels ") + ids[l] + " of " + in.shortName + " (" + names[l] + ")";
    p.painter->paint(img, lut, origin, p.originOf);
}

// The grid: the first input's extent at the import voxel size. Images without
// orientation must share one grid: nothing says how they lie relative to each other.
void paintInputs(const std::vector<Input>& inputs, const ImportOptions& options, const std::vector<std::string>& labelMaps,
                 Painting& p) {
    for (const Input& in : inputs) {
        NiftiImage img = readNiftiImage(in.path);
        if (!p.grid) {
            p.grid = gridCovering(img, options.voxelMm);
            p.painter = std::make_unique<Painter>(*p.grid);
            p.reference = img;
            p.reference->values.clear();
        }
        p.gridsSeen.insert(gridText(img));
        if (!img.hasOrientation) {
            if (!p.firstNoOrientationHeader) {
                p.firstNoOrientationHeader = img;
                p.firstNoOrientationHeader->values.clear();
            } else if (!sameGrid(img, *p.firstNoOrientationHeader)) {
                throw Error(in.path + " and " + p.firstNoOrientationHeader->path +
                            ": on different grids and without orientation (qform and sform codes are 0), so they cannot be aligned");
            }
        }
        if (in.mask) paintMask(in, img, p);
        else paintMultilabel(in, img, labelMaps.front(), p);
    }
}

void addPaintingWarnings(const Painting& p, const std::vector<std::string>& notUsed, std::vector<std::string>& warnings) {
    if (!p.emptyOptional.empty()) {
        std::string list;
        for (size_t i = 0; i < p.emptyOptional.size() && i < kMaxListedOrigins; ++i) list += (i ? ", " : "") + p.emptyOptional[i];
        warnings.push_back(std::to_string(p.emptyOptional.size()) + " empty mask(s) ignored (" + list +
                           (p.emptyOptional.size() > kMaxListedOrigins ? ", ..." : "") + ")");
    }
    if (p.gridsSeen.size() > 1)
        warnings.push_back("masks on " + std::to_string(p.gridsSeen.size()) + " different grids were resampled onto one grid");
    if (!notUsed.empty())
        warnings.push_back(std::to_string(notUsed.size()) + " file(s) name structures the trainer does not use (e.g. " + notUsed.front() +
                           "), ignored");
}

// Whether the painting gave label l at least kMinStructureMl (voxels of `ml` millilitres).
bool painted(const Painting& p, double ml, uint8_t l) { return double(p.painter->count(l)) * ml >= kMinStructureMl; }

// Refuses a segmentation without the structures the trainer needs, saying where they come from.
void requireStructures(const ImportOptions& options, const Painting& p, double ml) {
    auto present = [&](uint8_t l) { return painted(p, ml, l); };
    const bool anyChamber = present(labels::kAtriumLeft) || present(labels::kAtriumRight) || present(labels::kVentricleLeft) ||
                            present(labels::kVentricleRight);
    if (!anyChamber && present(kHeartRemainder))
        throw Error(joinPaths(options.paths) +
                    ": the heart is one mask (TotalSegmentator's 'total' task, heart.nii.gz); the chambers come from its "
                    "'heartchambers_highres' task: TotalSegmentator -i CT.nii.gz -o seg_heart --task heartchambers_highres, then "
                    "give both: --nifti seg_total,seg_heart");
    if (!p.emptyRequired.empty())
        throw Error(p.emptyRequired.front() + ": empty mask (no voxel set), but the trainer needs " +
                    nameOfLabel(projectLabelOfStructure(stemOf(fs::path(p.emptyRequired.front()).filename().string()))));
    std::string missing;
    for (uint8_t l : requiredStructures())
        if (!present(l)) missing += (missing.empty() ? "" : "; ") + nameOfLabel(l) + " (" + taskHint(l) + ")";
    if (!missing.empty()) throw Error(joinPaths(options.paths) + ": the segmentation lacks " + missing);
}

// Masks and multilabel maps onto one grid, by priority; then what the segmentation lacks.
ImportedSegmentation importSegmentations(const ImportOptions& options) {
    const std::vector<std::string> labelMaps = splitList(options.labels);
    std::vector<std::string> files;
    for (const auto& p : options.paths)
        if (!fs::is_directory(p)) files.push_back(p);
    if (!files.empty() && labelMaps.size() != 1 && labelMaps.size() != files.size())
        throw Error("--labels: give one class map for all multilabel files, or one per file (" + std::to_string(files.size()) +
                    " files, " + std::to_string(labelMaps.size()) + " class maps)");
    if (files.empty() && !labelMaps.empty())
        throw Error("--labels " + options.labels + ": a class map applies to a multilabel file, not to a mask folder (" +
                    joinPaths(options.paths) + "): the folder's file names name the structures");
    ImportedSegmentation out;
    std::vector<std::string> notUsed;
    const std::vector<Input> inputs = gatherInputs(options, labelMaps, out.format, notUsed);

    Painting painting;
    paintInputs(inputs, options, labelMaps, painting);
    painting.painter->checkOverlaps();
    painting.painter->countFiles(painting.originOf);
    addPaintingWarnings(painting, notUsed, out.warnings);

    LabelVolume& v = *painting.grid;
    const double ml = v.voxelVolumeMl();
    requireStructures(options, painting, ml);
    deriveMissingStructures(v, painting.originOf, out.warnings);
    if (!painted(painting, ml, labels::kAtrialAppendageLeft)) {
        // Without atrial_appendage_left the appendage is part of the LA, as in the seed's data.
        painting.originOf[labels::kAtriumLeft] += " (the LAA is part of it: no atrial_appendage_left given)";
    }
    out.volume = std::move(v);
    collectSources(out, painting.originOf);
    if (!options.ctPath.empty()) attachCt(options.ctPath, &*painting.reference, out);
    return out;
}

} // namespace

ImportedSegmentation importSegmentation(const ImportOptions& options) {
    options.validate();
    if (options.paths.empty())
        throw Error(options.ctPath + ": a CT alone is not enough: the trainer needs its structures; segment it first (" + kSegmentCommands +
                    "), then give --nifti seg_total,seg_heart --ct " + options.ctPath);
    const bool single = options.paths.size() == 1 && !fs::is_directory(options.paths[0]);
    if (single && options.labels.empty()) return importProjectMap(options.paths[0], options);
    return importSegmentations(options);
}

} // namespace teesim::anatomy
