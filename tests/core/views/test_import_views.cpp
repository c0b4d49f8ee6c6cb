// A chest CT's TotalSegmentator output (built here from an exported cohort patient, since no
// real scan ships with the project) becomes a patient whose views plan and render.

#include "anatomy/cohort.h"
#include "anatomy/segmentation_export.h"
#include "anatomy/segmentation_import.h"
#include "anatomy/tissue_table.h"
#include "probe/kinematics.h"
#include "usim/simulator.h"
#include "views/view_planner.h"

#include <QtTest/QtTest>

#include <filesystem>

using namespace teesim;
using namespace teesim::anatomy;
namespace fs = std::filesystem;

namespace {

// The seed paper's six views (its five standard views and the LAA view).
const char* const kOriginalViews[] = {"me_4ch", "me_5ch", "me_2ch", "me_lax", "me_av_sax", "me_laa"};

// NIfTI stores the voxel-to-world transform in float32: the round trip moves the grid by
// ~1e-5 mm, which the planner's search may carry into its result at about this size.
constexpr double kFloatAffineMm = 0.01;
constexpr double kFloatAffineDeg = 0.01;

} // namespace

class TestImportViews : public QObject {
    Q_OBJECT
    QTemporaryDir m_tmp;
    fs::path m_dir;
    Phantom m_phantom;

private Q_SLOTS:
    void initTestCase() {
        auto cohort = Cohort::byName("default");
        m_phantom = cohort->phantom(cohort->defaultPatientId());
        m_dir = fs::path(m_tmp.path().toStdString()) / "P";
        exportTotalSegmentator(m_phantom.volume, m_dir.string());
    }

    void exportThenImportPlansTheSameViews() {
        // All three folders give back the label image, so the planner finds the same views.
        ImportOptions o;
        o.paths = {m_dir.string()};
        ImportedSegmentation s = importSegmentation(o);
        const PatientPtr imported = Patient::fromLabelVolume("imported", std::move(s.volume));
        const PatientPtr original = Patient::fromLabelVolume("original", m_phantom.volume);
        const views::ViewPlanner planner(*imported), reference(*original);
        for (const char* view : kOriginalViews) {
            const views::PlannedView a = planner.plan(view), b = reference.plan(view);
            QVERIFY2(a.ok() && b.ok(), view);
            const probe::PoseError e = probe::poseError(a.plane, b.plane);
            QVERIFY2(e.positionMm < kFloatAffineMm && e.angleDeg < kFloatAffineDeg,
                     qPrintable(QString("%1: %2 mm / %3 deg").arg(view).arg(e.positionMm).arg(e.angleDeg)));
        }
    }

    void totalSegmentatorFoldersPlanAndRenderTheOriginalViews() {
        // What TotalSegmentator gives (no walls, no valves: they are derived) plans each of the
        // six views inside its guideline omniplane range, showing the structures it needs.
        ImportOptions o;
        o.paths = {(m_dir / "total").string(), (m_dir / "heartchambers_highres").string()};
        ImportedSegmentation s = importSegmentation(o);
        const PatientPtr imported = Patient::fromLabelVolume("imported", std::move(s.volume));
        const views::ViewPlanner planner(*imported);
        const usim::Simulator sim(imported);
        for (const char* view : kOriginalViews) {
            const views::PlannedView pv = planner.plan(view);
            QVERIFY2(pv.ok(), (std::string(view) + ": " + pv.reason).c_str());
            QVERIFY2(pv.showsRequired(), view);
            const auto& def = views::ViewCatalogue::defaultCatalogue().find(view);
            QVERIFY2(pv.state.omniplaneDeg >= def.omniplaneMinDeg - 1e-6 && pv.state.omniplaneDeg <= def.omniplaneMaxDeg + 1e-6, view);
            // Rendered: the image shows tissue, and the label image the left atrium every one
            // of these views looks through.
            const usim::UltrasoundImage img = sim.render(pv.plane, 128, 128, 1);
            QVERIFY2(cv::mean(img.bmode)[0] > 5.0, view);
            const cv::Mat lab = sim.renderLabels(pv.plane, 128, 128);
            QVERIFY2(cv::countNonZero(lab == labels::kAtriumLeft) > 50, view);
        }
    }
};

QTEST_APPLESS_MAIN(TestImportViews)
#include "test_import_views.moc"
