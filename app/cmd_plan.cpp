// tee-cli plan: the standard-view table of a patient.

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
#include "views/view_planner.h"
#include "common/atomic_file.h"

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

const char* const kPlanUsage =
    "usage: tee-cli plan [patient options] [--json PATH]\n"
    "\n"
    "Finds each standard view's probe state and prints state, residual and visible structures.\n"
    "\n"
    "patient options:\n%s"
    "options:\n"
    "  --json PATH         also write the table as JSON\n";


namespace {

std::string visibleList(const views::Coverage& cov, double minFraction) {
    const auto& t = anatomy::TissueTable::defaultTable();
    std::string out;
    for (const auto& e : t.entries()) {
        if (e.id == anatomy::labels::kSoftTissue || e.id == anatomy::labels::kBackground) continue;
        if (cov[e.id] >= minFraction) out += (out.empty() ? "" : ", ") + e.display;
    }
    return out;
}

} // namespace

int cmdPlan(const std::vector<std::string>& argv) {
    const app::Args args(argv, withPatientOptionNames({"json"}), {"help"});
    if (args.has("help")) {
        std::cout << withPatientOptions(kPlanUsage);
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    const LoadedPatient lp = loadPatient(args);
    const views::ViewPlanner planner(*lp.patient);
    const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
    Json out = Json::array();
    std::printf("Standard views of %s (%s). The change column is the manoeuvre from the neighbouring view (from):\n"
                "advance mm (+ deeper), rotation deg (+ clockwise), anteflexion deg, lateral flexion deg.\n\n",
                lp.patient->id().c_str(), lp.source.c_str());
    std::printf("| view | omniplane deg | from | manoeuvre | change (adv, rot, ante, lat) | advance mm | rotation deg | anteflex deg | lateral deg | residual mm | status | visible structures |\n");
    std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    const auto fromOf = [&](const views::ViewDefinition& v) { return v.from.empty() ? nullptr : &catalogue.find(v.from); };
    for (const auto& group : catalogue.groups()) {
        std::printf("| **%s** | | | | | | | | | | | |\n", group.c_str());
        for (const auto* vp : catalogue.group(group)) {
            const views::ViewDefinition& v = *vp;
            const views::PlannedView pv = planner.plan(v);
            const std::string status = pv.ok() ? "ok" : std::string(views::toString(pv.status)) + ": " + pv.reason;
            Json row = {{"view", v.id}, {"name", v.name}, {"group", v.group}, {"from", v.from}, {"manoeuvre", v.manoeuvre},
                        {"status", views::toString(pv.status)}, {"reason", pv.reason}};
            const auto* from = fromOf(v);
            if (!pv.available()) {
                std::printf("| %s | %g-%g | %s | %s | | | | | | | %s | |\n", v.name.c_str(), v.omniplaneMinDeg, v.omniplaneMaxDeg,
                            from ? from->name.c_str() : "", v.manoeuvre.c_str(), status.c_str());
                out.push_back(row);
                continue;
            }
            std::string change;
            if (from) {
                const views::PlannedView ref = planner.plan(*from);
                char buf[96];
                std::snprintf(buf, sizeof buf, "%+.0f, %+.0f, %+.0f, %+.0f", pv.state.advanceMm - ref.state.advanceMm,
                              pv.state.rotationDeg - ref.state.rotationDeg, pv.state.anteflexDeg - ref.state.anteflexDeg,
                              pv.state.lateralFlexDeg - ref.state.lateralFlexDeg);
                change = buf;
            }
            std::printf("| %s | %.0f | %s | %s | %s | %.1f | %.1f | %.1f | %.1f | %.1f | %s | %s |\n", v.name.c_str(),
                        pv.state.omniplaneDeg, from ? from->name.c_str() : "", v.manoeuvre.c_str(), change.c_str(), pv.state.advanceMm,
                        pv.state.rotationDeg, pv.state.anteflexDeg, pv.state.lateralFlexDeg, pv.residualMm, status.c_str(),
                        visibleList(pv.coverage, v.minFraction).c_str());
            Json visible = Json::object();
            for (const auto& e : anatomy::TissueTable::defaultTable().entries())
                if (pv.coverage[e.id] >= v.minFraction) visible[e.name] = pv.coverage[e.id];
            row.update({{"state", stateJson(pv.state)}, {"residual_mm", pv.residualMm}, {"normal_residual_deg", pv.normalResidualDeg},
                        {"plane", planeJson(pv.plane)}, {"shows_required", pv.showsRequired()}, {"missing", pv.missing},
                        {"unexpected", pv.unexpected}, {"visible", visible}});
            out.push_back(row);
        }
    }
    if (args.has("json")) {
        writeFileAtomic(args.get("json"), Json{{"patient", lp.patient->id()}, {"views", out}}.dump(2) + "\n");
        std::printf("\nwritten: %s\n", args.get("json").c_str());
    }
    return 0;
}

} // namespace teesim::app
