// Tests of the measurement package: a traced outline's area, the method of discs against shapes
// whose volume is known, refusals, and the biplane ejection fraction of a cohort patient
// measured from the LV cavity traced on its ME 4CH and ME 2CH label images at end-diastole and
// end-systole, against the EF the patient's heart was set to beat with.
#include "usim/measurements.h"

#include "anatomy/cohort.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "usim/beating_heart.h"
#include "views/view_planner.h"

#include <QtTest/QtTest>

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <numbers>

using namespace teesim;
using usim::measure::PlanePoint;

namespace {
constexpr int kFinePx = 384;  // about 0.4 mm pixels at the default depth
constexpr double kPiValue = std::numbers::pi;

// Half an ellipse, traced as a machine asks: from the hinge (-a, 0) round through the apex (0, c)
// to the hinge (a, 0).
std::vector<PlanePoint> halfEllipse(double a, double c, int points = 400) {
    std::vector<PlanePoint> trace;
    for (int i = 0; i <= points; ++i) {
        const double t = kPiValue * i / points;
        trace.emplace_back(-a * std::cos(t), c * std::sin(t));
    }
    return trace;
}
} // namespace

class TestMeasurements : public QObject {
    Q_OBJECT

private Q_SLOTS:
    void anOutlinesAreaIsItsEnclosedArea() {
        QCOMPARE(usim::measure::outlineAreaMm2({{0, 0}, {10, 0}, {10, 20}, {0, 20}}), 200.0);
        QCOMPARE(usim::measure::outlineAreaMm2({{0, 0}, {0, 20}, {10, 20}, {10, 0}}), 200.0);  // either way round
        QCOMPARE(usim::measure::outlineAreaMm2({{0, 0}, {10, 0}}), 0.0);
        std::vector<PlanePoint> circle;
        for (int i = 0; i < 720; ++i) circle.emplace_back(15 * std::cos(2 * kPiValue * i / 720), 40 + 15 * std::sin(2 * kPiValue * i / 720));
        QVERIFY(std::abs(usim::measure::outlineAreaMm2(circle) - kPiValue * 225) < 0.01 * kPiValue * 225);
    }

    void theMethodOfDiscsMeasuresAHalfEllipsoid() {
        // A half-ellipsoid of semi-axes 22 and 18 mm across and 70 mm long, seen in its two
        // orthogonal long-axis planes: 2/3 π a b c.
        const double a = 22, b = 18, c = 70;
        const auto planeA = halfEllipse(a, c), planeB = halfEllipse(b, c);
        const usim::measure::LongAxis axis = usim::measure::tracedLongAxis(planeA);
        QVERIFY(axis.baseMm.norm() < 1e-9);
        QVERIFY((axis.apexMm - PlanePoint(0, c)).norm() < 1e-6);
        const auto pa = usim::measure::discProfile(planeA, axis), pb = usim::measure::discProfile(planeB, usim::measure::tracedLongAxis(planeB));
        QCOMPARE(int(pa.diametersMm.size()), usim::measure::kSimpsonDiscs);
        QVERIFY(std::abs(pa.diametersMm.front() - 2 * a * std::sqrt(1 - std::pow(0.025, 2))) < 0.05);
        const double truth = 2.0 / 3.0 * kPiValue * a * b * c / 1000.0;
        const double biplane = usim::measure::biplaneVolumeMl(pa, pb);
        qInfo("half-ellipsoid: %.2f ml by 20 discs, %.2f ml exactly", biplane, truth);
        QVERIFY(std::abs(biplane - truth) < 0.01 * truth);
        // One plane takes its discs as circles: a half-spheroid of radius a.
        const double spheroid = 2.0 / 3.0 * kPiValue * a * a * c / 1000.0;
        QVERIFY(std::abs(usim::measure::singlePlaneVolumeMl(pa) - spheroid) < 0.01 * spheroid);
        // The axis does not have to be vertical: the same outline turned by 35 degrees.
        Eigen::Rotation2Dd turn(35 * kPiValue / 180);
        std::vector<PlanePoint> turned;
        for (const PlanePoint& p : planeA) turned.push_back(turn * p + PlanePoint(5, 60));
        const auto pt = usim::measure::discProfile(turned, usim::measure::tracedLongAxis(turned));
        QVERIFY(std::abs(usim::measure::biplaneVolumeMl(pt, pb) - biplane) < 1e-6 * biplane);
        QCOMPARE(usim::measure::ejectionFractionPercent(120, 48), 60.0);
    }

    void badMeasurementsAreRefused() {
        QVERIFY_THROWS_EXCEPTION(Error, usim::measure::tracedLongAxis({{0, 0}, {1, 1}}));
        const auto p = usim::measure::discProfile(halfEllipse(20, 60), usim::measure::tracedLongAxis(halfEllipse(20, 60)));
        const auto q = usim::measure::discProfile(halfEllipse(20, 60), usim::measure::tracedLongAxis(halfEllipse(20, 60)), 10);
        QVERIFY_THROWS_EXCEPTION(Error, usim::measure::biplaneVolumeMl(p, q));
        QVERIFY_THROWS_EXCEPTION(Error, usim::measure::biplaneVolumeMl(p, {}));
        QVERIFY_THROWS_EXCEPTION(Error, usim::measure::discProfile(halfEllipse(20, 60), {}, 0));
        QVERIFY_THROWS_EXCEPTION(Error, usim::measure::ejectionFractionPercent(0, 10));
    }

    void theBiplaneEjectionFractionOfAPatientIsItsSetEf() {
        // The LV cavity traced on the ME 4CH and ME 2CH label images at end-diastole and
        // end-systole (the cavity's outline with the mitral leaflets), its long axis from the mitral annulus centre to
        // the LV apex (the landmarks, moved with the heart, in the plane): the biplane EF is
        // the patient's EF within 5 points.
        auto cohort = anatomy::Cohort::byName("default");
        const std::string id = cohort->defaultPatientId();
        auto patient = cohort->patient(id);
        auto ed = std::make_shared<const usim::Simulator>(patient);
        const anatomy::CardiacParameters parameters = cohort->cardiacParameters(id);
        const usim::BeatingHeart heart(ed, parameters);
        const double es = heart.cycle().phaseAt(heart.cycle().timing().ejectionEndS);
        const views::ViewPlanner planner(*patient);
        const usim::SectorLayout layout = usim::SectorLayout::make(ed->config().sector, kFinePx, kFinePx);
        auto profileAt = [&](const char* view, double phase) {
            const views::PlannedView pv = planner.plan(views::ViewCatalogue::defaultCatalogue().find(view));
            if (!pv.ok()) qFatal("no %s plan", view);
            const probe::ImagePlane plane = planner.kinematics().forward(pv.state).plane;
            // Traced as a sonographer does, along the endocardium and across the annulus: the
            // mitral leaflets inside the ventricle (open in diastole, coapting below the annulus
            // in systole) lie within the trace.
            const cv::Mat labels = heart.at(phase).renderLabels(plane, kFinePx, kFinePx);
            const cv::Mat cavity = (labels == anatomy::labels::kVentricleLeft) | (labels == anatomy::labels::kValveMitral);
            std::vector<std::vector<cv::Point>> contours;
            cv::findContours(cavity, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
            if (contours.empty()) qFatal("no LV cavity in %s", view);
            const auto& largest = *std::max_element(contours.begin(), contours.end(),
                                                    [](const auto& a, const auto& b) { return cv::contourArea(a) < cv::contourArea(b); });
            std::vector<PlanePoint> outline;
            for (const cv::Point& p : largest) {
                double x, d;
                layout.pixelToPlane(p.x, p.y, x, d);
                outline.emplace_back(x, d);
            }
            auto inPlane = [&](const Vec3& world) {
                const Vec3 v = heart.motion().displace(world, phase) - plane.originMm;
                return PlanePoint(v.dot(plane.lateral()), v.dot(plane.axial()));
            };
            const usim::measure::LongAxis axis{inPlane(patient->landmarks().mitralCentre), inPlane(patient->landmarks().lvApex)};
            return usim::measure::discProfile(outline, axis);
        };
        const double edv = usim::measure::biplaneVolumeMl(profileAt("me_4ch", 0), profileAt("me_2ch", 0));
        const double esv = usim::measure::biplaneVolumeMl(profileAt("me_4ch", es), profileAt("me_2ch", es));
        const double ef = usim::measure::ejectionFractionPercent(edv, esv);
        qInfo("%s: EDV %.1f ml, ESV %.1f ml, biplane EF %.1f %% (set %.1f %%)", id.c_str(), edv, esv, ef, 100 * parameters.ejectionFraction);
        QVERIFY(edv > 40 && esv > 10);
        QVERIFY(std::abs(ef - 100 * parameters.ejectionFraction) <= 5.0);
    }
};

QTEST_GUILESS_MAIN(TestMeasurements)
#include "test_measurements.moc"
