#include "cli_common.h"

#include "anatomy/cohort.h"
#include "anatomy/segmentation_import.h"
#include "common/error.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <initializer_list>
#include <sstream>

#include <unistd.h>

namespace fs = std::filesystem;

namespace teesim::app {

// libgomp's worker threads spin between parallel regions by default (its wait policy, read
// once when the library loads). On a small machine shared with other busy processes the
// spinning takes the cores those processes need and slows everyone (README, "Training
// throughput": beside a build and a training run a learner update took three times as long).
// So the commands that run libtorch start themselves again with OMP_WAIT_POLICY=PASSIVE
// unless the user chose a policy; kOmpDefaultMarker tells the new process it was tee-cli's choice.
constexpr const char* kOmpDefaultMarker = "TEE_OMP_WAIT_POLICY_DEFAULT";

void execWithPassiveOmpWait(char** argv, const std::string& command) {
    static const char* kTorchCommands[] = {"train", "eval", "calibrate", "bench"};
    if (std::getenv("OMP_WAIT_POLICY")) return;
    if (std::find(std::begin(kTorchCommands), std::end(kTorchCommands), command) == std::end(kTorchCommands)) return;
    ::setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    ::setenv(kOmpDefaultMarker, "1", 1);
    ::execv("/proc/self/exe", argv);
    // Still here: the libraries keep their default; say so and go on.
    std::fprintf(stderr, "warning: could not restart with OMP_WAIT_POLICY=PASSIVE (%s); OpenMP threads spin while idle\n",
                 std::strerror(errno));
    ::unsetenv("OMP_WAIT_POLICY");
    ::unsetenv(kOmpDefaultMarker);
}

// The OpenMP wait policy this process runs with, for the commands' first lines.
std::string ompWaitPolicyDescription() {
    const char* policy = std::getenv("OMP_WAIT_POLICY");
    if (!policy) return "OpenMP wait policy: library default (spinning)";
    return std::string("OpenMP wait policy: ") + policy +
           (std::getenv(kOmpDefaultMarker) ? " (tee-cli's default; set OMP_WAIT_POLICY to choose)" : " (OMP_WAIT_POLICY)");
}


const char* const kPatientOptions =
    "  --cohort NAME       default (929 patients) or laa (26, LAA labelled) [default]\n"
    "  --patient ID        a cohort patient, e.g. P001 [the cohort's first test patient]\n"
    "  --nifti PATHS       instead of a cohort patient: this project's label map (.nii/.nii.gz), or\n"
    "                      TotalSegmentator mask folders (comma-separated: the 'total' and\n"
    "                      'heartchambers_highres' tasks' output folders), or multilabel maps with --labels\n"
    "  --labels MAP        class map of a multilabel --nifti file: total, heartchambers_highres or a\n"
    "                      JSON file {\"1\": \"heart\", ...} (one, or one per file, comma-separated)\n"
    "  --ct PATH           the CT the labels were segmented from (.nii/.nii.gz, or its DICOM series folder): the echo model\n"
    "                      modulates each tissue's scattering by its HU (calcium bright, with a shadow)\n"
    "  --voxel-mm X        voxel size masks and multilabel maps are resampled to [1.5]\n";


std::string withPatientOptions(const char* usage) {
    char buf[4096];
    std::snprintf(buf, sizeof buf, usage, kPatientOptions);
    return buf;
}


// The options every command that loads a patient takes.
const std::initializer_list<const char*> kPatientOptionNames = {"cohort", "patient", "nifti", "labels", "ct", "voxel-mm"};

std::set<std::string> withPatientOptionNames(std::set<std::string> names) {
    for (const char* n : kPatientOptionNames) names.insert(n);
    return names;
}

LoadedPatient loadPatient(const app::Args& args) {
    if (args.has("ct") && !args.has("nifti")) {
        anatomy::ImportOptions o;
        o.ctPath = args.get("ct");
        anatomy::importSegmentation(o);  // refuses with the commands that segment the CT
    }
    if (args.has("nifti")) {
        if (args.has("patient")) throw UsageError("give either --patient or --nifti, not both");
        anatomy::ImportOptions o;
        o.paths = args.getList("nifti");
        if (o.paths.empty()) throw UsageError("--nifti needs a path");
        o.labels = args.get("labels");
        o.ctPath = args.get("ct");
        o.voxelMm = args.getDouble("voxel-mm", anatomy::kImportVoxelMm);
        if (!(o.voxelMm >= 0.5 && o.voxelMm <= 4.0)) throw UsageError("--voxel-mm must be in [0.5, 4]");
        anatomy::ImportedSegmentation s = anatomy::importSegmentation(o);
        for (const auto& w : s.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
        const std::string id = fs::path(o.paths.front()).filename().string();
        LoadedPatient lp;
        lp.source = args.get("nifti") + " (" + s.format + ")";
        lp.patient = anatomy::Patient::fromLabelVolume(id, std::move(s.volume), s.landmarks, {}, std::move(s.huVoxels));
        lp.imported = std::move(s);
        return lp;
    }
    if (args.has("labels")) throw UsageError("--labels needs --nifti (the multilabel file it describes)");
    auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
    const std::string id = args.get("patient", cohort->defaultPatientId());
    return {cohort->patient(id), "cohort " + cohort->config().name, {}, cohort->cardiacParameters(id)};
}

probe::ProbeState parseState(const std::string& text) {
    probe::DofVector a{};
    std::stringstream ss(text);
    std::string item;
    int n = 0;
    while (std::getline(ss, item, ',')) {
        if (n >= probe::ProbeState::kDof) throw UsageError("--state takes 5 comma-separated numbers");
        char* end = nullptr;
        a[n] = std::strtod(item.c_str(), &end);
        if (end == item.c_str() || *end != '\0') throw UsageError("--state: '" + item + "' is not a number");
        ++n;
    }
    if (n != probe::ProbeState::kDof) throw UsageError("--state takes 5 comma-separated numbers (advance,rotation,omniplane,anteflex,lateral)");
    return probe::ProbeState::fromArray(a);
}

Json stateJson(const probe::ProbeState& s) {
    return {{"advance_mm", s.advanceMm}, {"rotation_deg", s.rotationDeg}, {"omniplane_deg", s.omniplaneDeg},
            {"anteflex_deg", s.anteflexDeg}, {"lateral_flex_deg", s.lateralFlexDeg}};
}

Json planeJson(const probe::ImagePlane& p) {
    auto v = [](const Vec3& x) { return Json::array({x.x(), x.y(), x.z()}); };
    return {{"origin_mm", v(p.originMm)}, {"lateral", v(p.lateral())}, {"axial", v(p.axial())}, {"elevation", v(p.elevation())}};
}


volatile std::sig_atomic_t g_stop = 0;

} // namespace teesim::app
