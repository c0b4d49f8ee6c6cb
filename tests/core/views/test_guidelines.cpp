// The view library against the ASE/SCA guidelines on a sample of the cohort: each view shows
// its structures (at end-diastole, where it is planned, and at end-systole from the same pose),
// its omniplane lies in the guideline range, and the planned
// states differ between neighbouring views by the textbook manoeuvres (docs/ARCHITECTURE.md §2).

#include "anatomy/cohort.h"
#include "anatomy/heart_motion.h"
#include "anatomy/tissue_table.h"
#include "usim/simulator.h"
#include "views/view_planner.h"

#include <QtTest/QtTest>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <thread>

using namespace teesim;
using probe::ProbeState;

namespace {

constexpr int kSamplePatients = 50;
constexpr size_t kLastTestPatients = 12;
constexpr double kRequiredShare = 0.95;
constexpr double kEps = 1e-6;
constexpr double kChamberShare = 0.01;  // a chamber a view shows covers an area (1 % of the sector), not a sliver
// Views whose structures do not yet all stay in the ED-planned plane at end-systole on 95 % of
// the sample (measured and reported; the test fails once one of them holds, so that it moves to
// the asserted checks): TG 2CH loses the mitral valve in a fifth of the sample, whose mitral
// centre lies 4-16 mm off the plane already at ED (the plane catches the open leaflets only).
const std::set<std::string> kNotYetAtEndSystole = {"tg_2ch"};
const std::string kAtEndSystole = ": shows its structures at end-systole";

// The guideline omniplane ranges (Hahn 2013; Shanewise 1999), independent of views.json.
const std::map<std::string, std::pair<double, double>> kOmniplaneDeg = {
    {"me_4ch", {0, 20}},          {"me_5ch", {0, 20}},           {"me_mitral_commissural", {50, 70}},
    {"me_2ch", {80, 100}},        {"me_lax", {120, 160}},        {"me_av_lax", {120, 160}},
    {"me_asc_aortic_lax", {100, 150}}, {"me_asc_aortic_sax", {0, 30}}, {"me_av_sax", {25, 45}},
    {"me_rv_inflow_outflow", {50, 75}}, {"me_bicaval", {90, 110}}, {"me_laa", {60, 110}},
    {"tg_basal_sax", {0, 20}},    {"tg_mid_sax", {0, 20}},       {"tg_2ch", {80, 100}},
    {"tg_lax", {90, 120}},        {"tg_rv_inflow", {100, 120}},  {"deep_tg_lax", {0, 20}},
    {"desc_aortic_sax", {0, 10}}, {"desc_aortic_lax", {90, 100}}, {"ue_aortic_arch_lax", {0, 10}},
    {"ue_aortic_arch_sax", {80, 100}}};

using Plans = std::map<std::string, views::PlannedView>;
struct Check {
    std::string name;
    std::function<bool(const Plans&)> holds;
};

double delta(const Plans& p, const std::string& a, const std::string& b, int dof) {
    return p.at(a).state.toArray()[size_t(dof)] - p.at(b).state.toArray()[size_t(dof)];
}
bool within(double x, double lo, double hi) { return x >= lo - kEps && x <= hi + kEps; }

std::vector<Check> manoeuvreChecks() {
    enum { kAdv = 0, kRot = 1, kAnte = 3, kLat = 4 };
    std::vector<Check> c;
    c.push_back({"ME 4CH: flexion and lateral flexion within +-10 deg", [](const Plans& p) {
                     const ProbeState& s = p.at("me_4ch").state;
                     return within(s.anteflexDeg, -10, 10) && within(s.lateralFlexDeg, -10, 10);
                 }});
    for (const char* v : {"me_2ch", "me_lax"})
        c.push_back({std::string(v) + ": ME 4CH's depth +-5 mm, rotation and flexions within +-10 deg of it", [v](const Plans& p) {
                         return within(delta(p, v, "me_4ch", kAdv), -5, 5) && within(delta(p, v, "me_4ch", kRot), -10, 10) &&
                                within(delta(p, v, "me_4ch", kAnte), -10, 10) && within(delta(p, v, "me_4ch", kLat), -10, 10);
                     }});
    c.push_back({"me_5ch: from ME 4CH by withdrawing <= 10 mm and/or anteflexing <= 15 deg", [](const Plans& p) {
                     return within(delta(p, "me_5ch", "me_4ch", kAdv), -10, 0) && within(delta(p, "me_5ch", "me_4ch", kAnte), 0, 15) &&
                            within(delta(p, "me_5ch", "me_4ch", kRot), -10, 10) && within(delta(p, "me_5ch", "me_4ch", kLat), -10, 10);
                 }});
    c.push_back({"me_av_sax: withdrawn and turned clockwise from ME 4CH", [](const Plans& p) {
                     return delta(p, "me_av_sax", "me_4ch", kAdv) <= kEps && delta(p, "me_av_sax", "me_4ch", kRot) >= -kEps;
                 }});
    c.push_back({"me_bicaval: turned clockwise from ME 2CH", [](const Plans& p) { return delta(p, "me_bicaval", "me_2ch", kRot) > 0; }});
    c.push_back({"me_laa: withdrawn (or level) and not turned clockwise from ME 2CH", [](const Plans& p) {
                     return delta(p, "me_laa", "me_2ch", kAdv) <= kEps && delta(p, "me_laa", "me_2ch", kRot) <= 5 + kEps;
                 }});
    c.push_back({"me_asc_aortic_lax: withdrawn 5-25 mm from ME AV LAX", [](const Plans& p) {
                     return within(delta(p, "me_asc_aortic_lax", "me_av_lax", kAdv), -25, -5);
                 }});
    for (const char* v : {"tg_basal_sax", "tg_mid_sax", "tg_2ch", "tg_lax", "tg_rv_inflow"})
        c.push_back({std::string(v) + ": 60-120 mm deeper than ME 4CH, anteflexed", [v](const Plans& p) {
                         return within(delta(p, v, "me_4ch", kAdv), 60, 120) && p.at(v).state.anteflexDeg > 0;
                     }});
    c.push_back({"deep_tg_lax: deeper than TG mid SAX (90-180 mm deeper than ME 4CH), strongly anteflexed", [](const Plans& p) {
                     return within(delta(p, "deep_tg_lax", "me_4ch", kAdv), 90, 180) && delta(p, "deep_tg_lax", "tg_mid_sax", kAdv) > 0 &&
                            p.at("deep_tg_lax").state.anteflexDeg >= 30 - kEps;
                 }});
    c.push_back({"desc_aortic_sax: turned counter-clockwise from ME 4CH", [](const Plans& p) {
                     return delta(p, "desc_aortic_sax", "me_4ch", kRot) < 0;
                 }});
    for (const char* v : {"ue_aortic_arch_lax", "ue_aortic_arch_sax"})
        c.push_back({std::string(v) + ": 60-120 mm shallower than ME 4CH", [v](const Plans& p) {
                         return within(delta(p, v, "me_4ch", kAdv), -120, -60);
                     }});
    return c;
}

} // namespace

class TestGuidelines : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void catalogueIsTheLibrary() {
        const auto& cat = views::ViewCatalogue::defaultCatalogue();
        QCOMPARE(int(cat.views().size()), int(kOmniplaneDeg.size()));
        for (const auto& [id, range] : kOmniplaneDeg) QCOMPARE(cat.find(id).id, id);
        QCOMPARE(cat.groups(), (std::vector<std::string>{"mid-oesophageal", "transgastric", "aortic"}));
        for (const auto& v : cat.views()) {
            QVERIFY2(!v.group.empty() && !v.mustShow.empty(), v.id.c_str());
            QVERIFY2(v.id == "me_4ch" || !v.from.empty(), (v.id + " has no neighbouring view").c_str());
        }
    }

    void everyViewRendersForTheDefaultPatient() {
        auto cohort = anatomy::Cohort::byName("default");
        const anatomy::PatientPtr p = cohort->patient(cohort->defaultPatientId());
        const views::ViewPlanner planner(*p);
        const usim::Simulator sim(p);
        const auto& tissues = anatomy::TissueTable::defaultTable();
        for (const auto& v : planner.catalogue().views()) {
            const views::PlannedView pv = planner.plan(v);
            QVERIFY2(pv.ok(), qPrintable(QString::fromStdString(v.id + ": " + pv.reason)));
            const usim::UltrasoundImage img = sim.render(pv.plane, 128, 128, 1);
            for (const auto& name : v.mustShow) {
                int id = tissues.idOf(name);
                if (!p->hasStructure(uint8_t(id))) id = tissues.idOf(planner.catalogue().standInFor(name));
                QVERIFY2(cv::countNonZero(img.labels == id) > 0, qPrintable(QString::fromStdString(v.id + " image lacks " + name)));
            }
        }
    }

    void guidelinesHoldOnTheCohortSample() {
        auto cohort = anatomy::Cohort::byName("default");
        const auto& entries = cohort->entries();
        const size_t stride = entries.size() / kSamplePatients;
        std::vector<std::string> ids;
        for (int i = 0; i < kSamplePatients; ++i) ids.push_back(entries[size_t(i) * stride].id);
        // And the test split's last patients (where ME 5CH once showed the RA as a sliver).
        const std::vector<std::string> test = cohort->splitIds(anatomy::Split::Test);
        for (size_t i = test.size() - kLastTestPatients; i < test.size(); ++i)
            if (std::find(ids.begin(), ids.end(), test[i]) == ids.end()) ids.push_back(test[i]);
        const int sampled = int(ids.size());

        const auto& cat = views::ViewCatalogue::defaultCatalogue();
        const auto& tissues = anatomy::TissueTable::defaultTable();
        const std::vector<Check> manoeuvres = manoeuvreChecks();
        std::map<std::string, int> passes;
        std::map<std::string, std::string> firstFailure;
        std::mutex mutex;
        auto record = [&](const std::string& check, bool ok, const std::string& why) {
            std::lock_guard<std::mutex> lock(mutex);
            passes[check] += ok ? 1 : 0;
            if (!ok && !firstFailure.count(check)) firstFailure[check] = why;
        };
        auto work = [&](size_t first) {
            for (size_t i = first; i < ids.size(); i += 2) {
                anatomy::Phantom ph = cohort->phantom(ids[i]);
                const anatomy::PatientPtr p = anatomy::Patient::fromLabelVolume(ids[i], std::move(ph.volume), ph.landmarks);
                const views::ViewPlanner planner(*p);
                const anatomy::HeartMotion motion(*p, cohort->cardiacParameters(ids[i]));
                const anatomy::LabelVolume atEs = motion.labelsAt(motion.cycle().phaseAt(motion.cycle().timing().ejectionEndS));
                const views::PlannerConfig pc;
                Plans plans;
                for (const auto& v : cat.views()) plans[v.id] = planner.plan(v);
                for (const auto& v : cat.views()) {
                    const views::PlannedView& pv = plans[v.id];
                    record(v.id + ": shows its structures", pv.ok(), ids[i] + " " + pv.reason);
                    std::string slivers;
                    for (const auto& name : v.mustShow)
                        if (name.rfind("heart_atrium_", 0) == 0 || name.rfind("heart_ventricle_", 0) == 0) {
                            const double share = pv.coverage[size_t(tissues.idOf(name))];
                            if (share < kChamberShare) slivers += " " + name + " " + std::to_string(100 * share) + " %";
                        }
                    record(v.id + ": its chambers each cover 1 % of the sector", pv.ok() && slivers.empty(), ids[i] + slivers);
                    // At end-systole, from the same pose (the heart moved, the probe did not).
                    std::string missing;
                    if (pv.available()) {
                        const views::Coverage esCoverage = views::sectorCoverage(atEs, pv.plane, pc.sectorAngleDeg, pc.depthMm);
                        for (const auto& m : planner.missingStructures(v, esCoverage))
                            missing += " " + m + " (" + std::to_string(100 * esCoverage[size_t(tissues.idOf(m))]) + " %)";
                    }
                    record(v.id + kAtEndSystole, pv.ok() && missing.empty(), ids[i] + " lacks" + missing);
                    const auto [lo, hi] = kOmniplaneDeg.at(v.id);
                    record(v.id + ": omniplane in the guideline range", pv.available() && within(pv.state.omniplaneDeg, lo, hi),
                           ids[i] + " " + std::to_string(pv.state.omniplaneDeg));
                }
                for (const auto& c : manoeuvres) {
                    char buf[160];
                    const auto& s4 = plans.at("me_4ch").state;
                    std::snprintf(buf, sizeof buf, " (ME 4CH at %.1f mm, %.1f/%.1f/%.1f deg)", s4.advanceMm, s4.rotationDeg,
                                  s4.anteflexDeg, s4.lateralFlexDeg);
                    record(c.name, c.holds(plans), ids[i] + buf);
                }
            }
        };
        std::thread a(work, 0), b(work, 1);
        a.join();
        b.join();

        QString report;
        bool allHold = true;
        for (const auto& [check, n] : passes) {
            const bool holds = n >= int(std::ceil(kRequiredShare * sampled));
            const std::string view = check.substr(0, check.find(':'));
            const bool known = kNotYetAtEndSystole.count(view) && check == view + kAtEndSystole;
            allHold &= known ? !holds : holds;
            if (!holds || n < sampled)
                report += QString("\n  %1/%2 %3%4").arg(n).arg(sampled).arg(QString::fromStdString(check),
                                                                                    QString::fromStdString(firstFailure.count(check) ? "; e.g. " + firstFailure[check] : ""));
        }
        qInfo().noquote() << "checks below 100 %:" << (report.isEmpty() ? " none" : report);
        QVERIFY2(allHold, qPrintable("guideline checks under 95 % of the sample (or a view listed as not yet held at "
                                     "end-systole now holds):" + report));
    }
};

QTEST_APPLESS_MAIN(TestGuidelines)
#include "test_guidelines.moc"
