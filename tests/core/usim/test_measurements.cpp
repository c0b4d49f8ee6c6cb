// Tests of the measurement package: a traced outline's area, the method of discs against shapes
// whose volume is known, refusals, and the biplane ejection fraction of a cohort patient
// measured from the LV cavity traced on its ME 4CH and ME 2CH label images at end-diastole and
// end-systole, against the EF the patient's heart was set to beat with; calipers on label
// images (LVOT, LV wall, LAA ostium) against the sizes the patients were built with.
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
constexpr double kLvotCaliperBelowAnnulusMm = 5.0;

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
// A view's label image at end-diastole (the phantom as built), with calipers on it: the run of
// a set of labels from a point along an in-plane direction.
struct LabelImage {
    cv::Mat labels;
    usim::SectorLayout layout;
    probe::ImagePlane plane;

    LabelImage(const anatomy::PatientPtr& patient, const char* view) {
        const views::ViewPlanner planner(*patient);
        const views::PlannedView pv = planner.plan(views::ViewCatalogue::defaultCatalogue().find(view));
        if (!pv.ok()) qFatal("no %s plan", view);
        plane = planner.kinematics().forward(pv.state).plane;
        const usim::Simulator sim(patient);
        layout = usim::SectorLayout::make(sim.config().sector, kFinePx, kFinePx);
        labels = sim.renderLabels(plane, kFinePx, kFinePx);
    }
    PlanePoint inPlane(const Vec3& world) const {
        const Vec3 v = world - plane.originMm;
        return {v.dot(plane.lateral()), v.dot(plane.axial())};
    }
    PlanePoint directionInPlane(const Vec3& world) const {
        return PlanePoint(world.dot(plane.lateral()), world.dot(plane.axial())).normalized();
    }
    uint8_t labelAt(const PlanePoint& p) const {
        const int px = int(std::lround(layout.apexXPx + p.x() / layout.mmPerPixel));
        const int py = int(std::lround(layout.apexYPx + p.y() / layout.mmPerPixel));
        if (px < 0 || py < 0 || px >= labels.cols || py >= labels.rows) return 0;
        return labels.at<uint8_t>(py, px);
    }
    // How far from `from` along `dir` the labels stay in `set`, mm (0.1 mm steps).
    template <class Set>
    double runMm(const PlanePoint& from, const PlanePoint& dir, Set&& set, double maxMm = 80.0) const {
        double t = 0;
        while (t < maxMm && set(labelAt(from + t * dir))) t += 0.1;
        return t;
    }
};

// Patients of the shipped cohort the measurement tests caliper.
const std::vector<std::string> kCaliperedPatients = {"P006", "P016", "P019", "P021"};
constexpr double kCaliperToleranceMm = 1.5;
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

    // The LVOT's diameter in ME AV LAX, 5 mm below the aortic annulus across the root's axis
    // (inner edge to inner edge of the LV's outflow), and the LV wall in TG mid SAX (the
    // thinnest of 12 radial calipers from the cavity's centre, outside the papillary muscles):
    // each within 1.5 mm of the size the patient was built with.
    void theCohortsPatientsMeasureAsBuilt() {
        using namespace anatomy::labels;
        auto cohort = anatomy::Cohort::byName("default");
        for (const std::string& id : kCaliperedPatients) {
            auto patient = cohort->patient(id);
            const anatomy::PhantomParameters built = cohort->phantom(id).parameters;
            const anatomy::Landmarks& L = patient->landmarks();

            // At end-diastole, the phantom as built: the open anterior mitral leaflet hangs in the
            // outflow tract, so the caliper runs through it (in mid-systole, where the guidelines
            // measure, the moved tricuspid valve folds into some patients' LVOT image).
            const LabelImage lax(patient, "me_av_lax");
            const PlanePoint c = lax.inPlane(L.aorticValveCentre - kLvotCaliperBelowAnnulusMm * L.aorticRootAxis);
            const PlanePoint along = lax.directionInPlane(L.aorticRootAxis), across(-along.y(), along.x());
            auto outflow = [](uint8_t l) { return l == kVentricleLeft || l == kValveMitral; };
            const double lvotMm = lax.runMm(c, across, outflow) + lax.runMm(c, -across, outflow);
            // The LVOT narrows from the annulus by 1 mm over its 22 mm.
            const double builtLvotMm = 2 * (built.aorticAnnulusRadiusMm - kLvotCaliperBelowAnnulusMm / 22.0);

            const LabelImage sax(patient, "tg_mid_sax");
            cv::Moments m = cv::moments(sax.labels == kVentricleLeft, true);
            if (m.m00 < 100) qFatal("%s: no LV cavity in TG mid SAX", id.c_str());
            double cx, cd;
            sax.layout.pixelToPlane(m.m10 / m.m00, m.m01 / m.m00, cx, cd);
            double wallMm = 1e9;
            for (int k = 0; k < 12; ++k) {
                const double a = 2 * kPiValue * k / 12;
                const PlanePoint dir(std::cos(a), std::sin(a));
                double lastCavityMm = -1;  // beyond the papillary muscles, which lie in the cavity
                for (double t = 0; t < 60; t += 0.1)
                    if (sax.labelAt(PlanePoint(cx, cd) + t * dir) == kVentricleLeft) lastCavityMm = t;
                if (lastCavityMm < 0) continue;
                const PlanePoint edge = PlanePoint(cx, cd) + (lastCavityMm + 0.1) * dir;
                // A caliper the sector's edge cuts short measures nothing.
                const double runMm = sax.runMm(edge, dir, [](uint8_t l) { return l == kMyocardium; });
                if (sax.labelAt(edge + (runMm + 0.1) * dir) != kBackground) wallMm = std::min(wallMm, runMm);
            }
            qInfo("%s: LVOT %.1f mm (built %.1f), LV wall %.1f mm (built %.1f)", id.c_str(), lvotMm, builtLvotMm, wallMm,
                  built.lvWallMm);
            QVERIFY2(std::abs(lvotMm - builtLvotMm) <= kCaliperToleranceMm, id.c_str());
            QVERIFY2(std::abs(wallMm - built.lvWallMm) <= kCaliperToleranceMm, id.c_str());
        }
    }

    // The LAA's ostium in ME LAA on the LAA cohort (which labels the appendage): the span of its
    // edge with the LA, within 1.5 mm of the diameter it was built with.
    void theLaaOstiumMeasuresAsBuilt() {
        using namespace anatomy::labels;
        auto cohort = anatomy::Cohort::byName("laa");
        for (const anatomy::CohortEntry& entry : cohort->split(anatomy::Split::Test)) {
            const std::string& id = entry.id;
            auto patient = cohort->patient(id);
            const double builtMm = 2 * cohort->phantom(id).parameters.laaBaseRadiusMm;
            const LabelImage image(patient, "me_laa");
            std::vector<PlanePoint> edge;  // LAA pixels beside LA pixels
            const cv::Mat& l = image.labels;
            for (int y = 1; y + 1 < l.rows; ++y)
                for (int x = 1; x + 1 < l.cols; ++x) {
                    if (l.at<uint8_t>(y, x) != kAtrialAppendageLeft) continue;
                    const bool besideLa = l.at<uint8_t>(y - 1, x) == kAtriumLeft || l.at<uint8_t>(y + 1, x) == kAtriumLeft ||
                                          l.at<uint8_t>(y, x - 1) == kAtriumLeft || l.at<uint8_t>(y, x + 1) == kAtriumLeft;
                    if (!besideLa) continue;
                    double px, pd;
                    image.layout.pixelToPlane(x, y, px, pd);
                    edge.emplace_back(px, pd);
                }
            double spanMm = 0;
            for (const PlanePoint& a : edge)
                for (const PlanePoint& b : edge) spanMm = std::max(spanMm, (a - b).norm());
            qInfo("%s: LAA ostium %.1f mm (built %.1f)", id.c_str(), spanMm, builtMm);
            QVERIFY2(!edge.empty(), id.c_str());
            QVERIFY2(std::abs(spanMm - builtMm) <= kCaliperToleranceMm, id.c_str());
        }
    }
};

QTEST_GUILESS_MAIN(TestMeasurements)
#include "test_measurements.moc"
