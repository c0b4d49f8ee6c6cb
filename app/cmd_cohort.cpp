// tee-cli cohort: patients and splits; a patient's label map exported.

#include "commands.h"

#include "cli_args.h"
#include "cli_common.h"
#include "common/error.h"
#include "common/json_util.h"
#include "anatomy/cohort.h"
#include "anatomy/nifti_io.h"
#include "anatomy/segmentation_export.h"
#include "anatomy/segmentation_import.h"
#include "anatomy/tissue_table.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>

namespace fs = std::filesystem;

namespace teesim::app {

const char* const kCohortUsage =
    "usage: tee-cli cohort list [--cohort NAME] [--split train|val|test]\n"
    "       tee-cli cohort info [--cohort NAME] [--patient ID | --nifti PATHS [--labels MAP] [--ct PATH]]\n"
    "       tee-cli cohort export [--cohort NAME] [--patient ID] --out PATH.nii.gz [--ct-out CT.nii.gz]\n"
    "       tee-cli cohort export [--cohort NAME] [--patient ID] --format totalsegmentator --out DIR [--no-extras] [--ct-out CT.nii.gz]\n"
    "\n"
    "list prints patient IDs with their split; info prints a patient's structure volumes and\n"
    "generation cost, and for --nifti where each structure came from (file, label or derived);\n"
    "export writes the label map as NIfTI plus a landmark sidecar JSON, or with --format\n"
    "totalsegmentator the masks TotalSegmentator would write for it (DIR/total/,\n"
    "DIR/heartchambers_highres/ and, unless --no-extras, DIR/tee_extras/ with the structures\n"
    "TotalSegmentator does not segment); --ct-out also writes a synthetic CT (tissue-typical HU\n"
    "plus noise) on the same grid and orientation.\n";


namespace {

// cohort info --nifti: the imported patient's structures and where each came from.
int cohortInfoOfImport(const app::Args& args) {
    const auto t0 = std::chrono::steady_clock::now();
    const LoadedPatient lp = loadPatient(args);
    const auto t1 = std::chrono::steady_clock::now();
    const anatomy::LabelVolume& v = lp.patient->labels();
    const auto h = v.histogram();
    std::printf("patient %s: %s\n", lp.patient->id().c_str(), lp.source.c_str());
    std::printf("volume %dx%dx%d voxels of %.2f mm; %zu triangles; %.1f MB; read and built in %.2f s%s\n", v.dims.x(), v.dims.y(),
                v.dims.z(), v.spacingMm.x(), lp.patient->triangleCount(), lp.patient->memoryBytes() / 1e6,
                std::chrono::duration<double>(t1 - t0).count(), lp.patient->hasCt() ? "; with CT intensities" : "");
    const auto& table = anatomy::TissueTable::defaultTable();
    for (const auto& s : lp.imported.sources) {
        if (s.label == 0) {
            std::printf("  %-24s %s\n", "(CT)", s.origin.c_str());
            continue;
        }
        std::printf("  %-24s %8.1f mL  %s\n", table[s.label].name.c_str(), h[s.label] * v.voxelVolumeMl(), s.origin.c_str());
    }
    return 0;
}

// cohort export: this project's label map, or TotalSegmentator's mask folders; optionally a synthetic CT.
int cohortExport(const app::Args& args, const anatomy::Cohort& cohort, const std::string& id) {
    const std::string format = args.get("format", "nifti");
    if (format != "nifti" && format != "totalsegmentator") throw UsageError("--format must be nifti or totalsegmentator");
    if (!args.has("out")) throw UsageError(format == "nifti" ? "cohort export needs --out PATH.nii.gz" : "cohort export needs --out DIR");
    if (args.has("no-extras") && format != "totalsegmentator") throw UsageError("--no-extras goes with --format totalsegmentator");
    const std::string out = args.get("out");
    const anatomy::Phantom ph = cohort.phantom(id);
    anatomy::NiftiWriteOptions ctWrite;
    ctWrite.description = "synthetic CT (HU) of " + id;
    if (format == "nifti") {
        if (fs::path(out).has_parent_path()) fs::create_directories(fs::path(out).parent_path());
        anatomy::writeNiftiLabels(out, ph.volume);
        anatomy::writeLandmarkSidecar(out, ph.landmarks);
        std::printf("%s: label map written to %s (landmarks: %s)\n", id.c_str(), out.c_str(), anatomy::landmarkSidecarPath(out).c_str());
    } else {
        anatomy::TotalSegmentatorExportOptions o;
        o.extras = !args.has("no-extras");
        ctWrite.orientation = o.orientation;
        const auto folders = anatomy::exportTotalSegmentator(ph.volume, out, o);
        std::printf("%s: TotalSegmentator-style masks written to", id.c_str());
        for (const auto& f : folders) std::printf(" %s", f.c_str());
        std::printf("\n");
    }
    if (args.has("ct-out")) {
        const std::string ct = args.get("ct-out");
        if (fs::path(ct).has_parent_path()) fs::create_directories(fs::path(ct).parent_path());
        anatomy::writeNiftiInt16(ct, ph.volume, anatomy::syntheticCt(ph.volume, cohort.entry(id).seed), ctWrite);
        std::printf("%s: synthetic CT written to %s\n", id.c_str(), ct.c_str());
    }
    return 0;
}

} // namespace

int cmdCohort(const std::vector<std::string>& argv) {
    const app::Args args(argv, withPatientOptionNames({"split", "out", "format", "ct-out"}), {"help", "no-extras"});
    if (args.has("help")) {
        std::cout << kCohortUsage;
        return 0;
    }
    if (args.positional().size() != 1) throw UsageError("cohort needs one action: list, info or export");
    const std::string action = args.positional().front();
    if (action == "info" && args.has("nifti")) return cohortInfoOfImport(args);
    if (args.has("nifti") || args.has("labels") || args.has("ct") || args.has("voxel-mm"))
        throw UsageError("--nifti, --labels, --ct and --voxel-mm go with 'cohort info' only");
    auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
    if (action == "list") {
        std::vector<anatomy::CohortEntry> entries = cohort->entries();
        if (args.has("split")) entries = cohort->split(anatomy::parseSplit(args.get("split")));
        const auto& c = cohort->config();
        std::printf("# cohort %s: %d train / %d val / %d test; default patient %s\n", c.name.c_str(), c.trainCount,
                    c.validationCount, c.testCount, cohort->defaultPatientId().c_str());
        for (const auto& e : entries) std::printf("%s %s\n", e.id.c_str(), anatomy::toString(e.split));
        return 0;
    }
    const std::string id = args.get("patient", cohort->defaultPatientId());
    if (action == "info") {
        const auto t0 = std::chrono::steady_clock::now();
        anatomy::Phantom ph = cohort->phantom(id);
        const auto t1 = std::chrono::steady_clock::now();
        auto p = anatomy::Patient::fromLabelVolume(id, ph.volume, ph.landmarks);
        const auto t2 = std::chrono::steady_clock::now();
        const auto h = ph.volume.histogram();
        std::printf("patient %s (%s split)\n", id.c_str(), anatomy::toString(cohort->entry(id).split));
        std::printf("volume %dx%dx%d voxels of %.2f mm; %zu triangles; %.1f MB\n", ph.volume.dims.x(), ph.volume.dims.y(),
                    ph.volume.dims.z(), ph.volume.spacingMm.x(), p->triangleCount(), p->memoryBytes() / 1e6);
        std::printf("label map %.3f s, meshes + centreline %.3f s\n", std::chrono::duration<double>(t1 - t0).count(),
                    std::chrono::duration<double>(t2 - t1).count());
        for (const auto& e : anatomy::TissueTable::defaultTable().entries())
            if (h[e.id]) std::printf("  %-24s %8.1f mL\n", e.name.c_str(), h[e.id] * ph.volume.voxelVolumeMl());
        return 0;
    }
    if (action == "export") return cohortExport(args, *cohort, id);
    throw UsageError("unknown cohort action '" + action + "' (expected list, info or export)");
}

} // namespace teesim::app
