// Tests of the simulator at keyframe phases of a cohort patient's cardiac cycle: the keyframes
// cover the cycle with end-diastole and end-systole among them, phase 0 is the static patient bit
// for bit, the heart empties in the ME 4CH image at end-systole while the structures outside it
// stay, the valves open and close in the views' label images, and the keyframes are the same
// whatever the thread count.
#include "usim/beating_heart.h"

#include "anatomy/cohort.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "usim/image_io.h"
#include "usim/tissue_anchor.h"
#include "views/view_planner.h"

#include <QtTest/QtTest>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

#include <memory>

using namespace teesim;

namespace {
constexpr int kSidePx = 192;
constexpr int kFinePx = 384;  // 0.5 mm pixels: a leaflet's thin edge resolved

int pixelsOf(const cv::Mat& labels, uint8_t label) { return cv::countNonZero(labels == label); }
}  // namespace

class TestBeatingHeart : public QObject {
    Q_OBJECT
    std::shared_ptr<anatomy::Cohort> m_cohort = anatomy::Cohort::byName("default");
    std::string m_id;
    std::shared_ptr<const usim::Simulator> m_ed;
    std::unique_ptr<usim::BeatingHeart> m_heart;
    probe::ImagePlane m_me4ch, m_avSax;

private Q_SLOTS:
    void initTestCase() {
        m_id = m_cohort->defaultPatientId();
        auto patient = m_cohort->patient(m_id);
        m_ed = std::make_shared<const usim::Simulator>(patient);
        QElapsedTimer t;
        t.start();
        m_heart = std::make_unique<usim::BeatingHeart>(m_ed, m_cohort->cardiacParameters(m_id));
        qInfo("%d keyframes built in %.2f s, %.1f MB besides the static patient", m_heart->keyframes(), t.elapsed() / 1000.0,
              m_heart->memoryBytes() / 1e6);
        const views::ViewPlanner planner(*patient);
        const views::PlannedView pv = planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_4ch"));
        QVERIFY(pv.ok());
        m_me4ch = planner.kinematics().forward(pv.state).plane;
        const views::PlannedView av = planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_av_sax"));
        QVERIFY(av.ok());
        m_avSax = planner.kinematics().forward(av.state).plane;
    }

    void keyframesCoverTheCycleWithEndDiastoleAndEndSystole() {
        const usim::BeatingHeart& h = *m_heart;
        QCOMPARE(h.keyframes(), usim::kDefaultHeartKeyframes);
        QCOMPARE(h.keyframePhase(0), 0.0);
        const double es = h.cycle().phaseAt(h.cycle().timing().ejectionEndS);
        bool hasEs = false;
        for (int k = 1; k < h.keyframes(); ++k) {
            QVERIFY(h.keyframePhase(k) > h.keyframePhase(k - 1));
            QVERIFY(h.keyframePhase(k) < 1.0);
            hasEs |= h.keyframePhase(k) == es;
            QCOMPARE(h.keyframeAt(h.keyframePhase(k)), k);
        }
        QVERIFY(hasEs);
        // The heart moves most in ejection and rapid filling: systole (37 % of the cycle) holds
        // at least a third of the keyframes.
        int inSystole = 0;
        for (int k = 0; k < h.keyframes(); ++k) inSystole += h.keyframePhase(k) < es;
        QVERIFY2(inSystole >= h.keyframes() / 3, qPrintable(QString::number(inSystole)));
        // The cycle wraps: just before the next R wave is end-diastole.
        QCOMPARE(h.keyframeAt(0.9999), 0);
        QCOMPARE(h.keyframeAt(1.0), 0);
        QCOMPARE(h.keyframeAt(-0.0001), 0);
        QVERIFY(&h.at(0.0) == m_ed.get());
        QVERIFY_THROWS_EXCEPTION(Error, h.keyframeAt(std::nan("")));
        QVERIFY_THROWS_EXCEPTION(Error, usim::BeatingHeart(m_ed, {}, 1));
        QVERIFY_THROWS_EXCEPTION(Error, usim::BeatingHeart(m_ed, {}, usim::kMaxHeartKeyframes + 1));
    }

    void theHeartEmptiesAtEndSystoleAndTheRestStays() {
        const usim::BeatingHeart& h = *m_heart;
        const double es = h.cycle().phaseAt(h.cycle().timing().ejectionEndS);
        const usim::UltrasoundImage ed = m_ed->render(m_me4ch, kSidePx, kSidePx, 1);
        const usim::UltrasoundImage atEs = h.at(es).render(m_me4ch, kSidePx, kSidePx, 1);
        const int lvEd = pixelsOf(ed.labels, anatomy::labels::kVentricleLeft);
        const int lvEs = pixelsOf(atEs.labels, anatomy::labels::kVentricleLeft);
        const double ef = m_cohort->cardiacParameters(m_id).ejectionFraction;
        qInfo("ME 4CH LV cavity: %d px at ED, %d at ES (EF %.2f)", lvEd, lvEs, ef);
        QVERIFY(lvEd > 500);
        // A slice of a cavity that loses EF of its volume loses about (1 - EF)^(2/3) of its area.
        QVERIFY(lvEs < 0.8 * lvEd);
        QVERIFY(lvEs > 0.2 * lvEd);
        QVERIFY(pixelsOf(atEs.labels, anatomy::labels::kMyocardium) > pixelsOf(ed.labels, anatomy::labels::kMyocardium));
        QVERIFY(cv::norm(ed.bmode, atEs.bmode, cv::NORM_L1) > 0);
        // The oesophagus and the spine do not move.
        for (uint8_t still : {anatomy::labels::kEsophagus, anatomy::labels::kSpine}) {
            const cv::Mat a = ed.labels == still, b = atEs.labels == still;
            QCOMPARE(cv::countNonZero(a != b), 0);
        }
    }

    void theValvesOpenAndCloseInTheViewsLabelImages() {
        // The keyframes the loop shows in early diastole (rapid filling) and mid-systole: in the
        // ME 4CH label image the mitral leaflets' tips are apart in early diastole and touch in
        // mid-systole; in ME AV SAX the aortic orifice is open in mid-systole and closed in
        // diastole. Distances in mm in the image's own scale.
        const usim::BeatingHeart& h = *m_heart;
        const anatomy::CardiacTiming& t = h.cycle().timing();
        const double midE = h.cycle().phaseAt(0.5 * (t.relaxationEndS + t.rapidFillingEndS));
        const double midSystole = h.cycle().phaseAt(0.5 * (t.contractionEndS + t.ejectionEndS));
        const double diastasis = h.cycle().phaseAt(0.5 * (t.rapidFillingEndS + t.atrialStartS));
        const double e = h.keyframePhase(h.keyframeAt(midE)), s = h.keyframePhase(h.keyframeAt(midSystole));
        QCOMPARE(h.cycle().stage(e), anatomy::CardiacStage::RapidFilling);
        QCOMPARE(h.cycle().stage(s), anatomy::CardiacStage::Ejection);
        const double mmPerPx = usim::SectorLayout::make(m_ed->config().sector, kSidePx, kSidePx).mmPerPixel;
        const double fineMmPerPx = usim::SectorLayout::make(m_ed->config().sector, kFinePx, kFinePx).mmPerPixel;
        // The pieces of a label holding its leftmost and its rightmost pixel (a valve seen across,
        // its two hinges on the annulus), and the least distance between them (mm; 0 when they
        // are one piece: the leaflets touch).
        auto tipGapMm = [&](const cv::Mat& labels, uint8_t label) {
            cv::Mat pieces;
            cv::connectedComponents(labels == label, pieces, 8);
            int left = 0, right = 0, leftX = pieces.cols, rightX = -1;
            for (int y = 0; y < pieces.rows; ++y)
                for (int x = 0; x < pieces.cols; ++x) {
                    const int id = pieces.at<int>(y, x);
                    if (id == 0) continue;
                    if (x < leftX) leftX = x, left = id;
                    if (x > rightX) rightX = x, right = id;
                }
            if (left == right) return 0.0;
            std::vector<cv::Point> a, b;
            for (int y = 0; y < pieces.rows; ++y)
                for (int x = 0; x < pieces.cols; ++x) {
                    if (pieces.at<int>(y, x) == left) a.push_back({x, y});
                    if (pieces.at<int>(y, x) == right) b.push_back({x, y});
                }
            double best = 1e9;
            for (const auto& p : a)
                for (const auto& q : b) best = std::min(best, std::hypot(p.x - q.x, p.y - q.y));
            return (best - 1) * fineMmPerPx;  // pixels between the pieces' edges
        };
        const double gapE = tipGapMm(h.at(e).renderLabels(m_me4ch, kFinePx, kFinePx), anatomy::labels::kValveMitral);
        const double gapS = tipGapMm(h.at(s).renderLabels(m_me4ch, kFinePx, kFinePx), anatomy::labels::kValveMitral);
        // The aortic orifice in ME AV SAX: how far the cusps lie from the (moved) annulus centre,
        // mm: shut, they meet there; open, they lie back against the root's wall.
        auto cuspDistanceMm = [&](double phase) {
            const cv::Mat labels = h.at(phase).renderLabels(m_avSax, kSidePx, kSidePx);
            const Vec3 c = h.motion().displace(m_ed->patient().landmarks().aorticValveCentre, phase) - m_avSax.originMm;
            const usim::SectorLayout L = usim::SectorLayout::make(m_ed->config().sector, kSidePx, kSidePx);
            const double cx = L.apexXPx + c.dot(m_avSax.lateral()) / mmPerPx, cy = L.apexYPx + c.dot(m_avSax.axial()) / mmPerPx;
            double nearest = 1e9;
            for (int y = 0; y < labels.rows; ++y)
                for (int x = 0; x < labels.cols; ++x)
                    if (labels.at<uint8_t>(y, x) == anatomy::labels::kValveAortic) nearest = std::min(nearest, std::hypot(x - cx, y - cy) * mmPerPx);
            return nearest;
        };
        const double shut = cuspDistanceMm(h.keyframePhase(h.keyframeAt(diastasis))), open = cuspDistanceMm(s);
        qInfo("ME 4CH mitral tips %.1f mm apart in early diastole (phase %.3f), %.1f mm in mid-systole (%.3f); ME AV SAX: the cusps "
              "%.1f mm from the annulus centre in diastole, %.1f mm in mid-systole",
              gapE, e, gapS, s, shut, open);
        QVERIFY(gapE >= 8.0);
        QCOMPARE(gapS, 0.0);
        QVERIFY(shut < 2.0);
        QVERIFY(open > 5.0);
    }

    void theSpeckleRidesWithTheTissue() {
        // A point of myocardium shows at end-systole the speckle it showed at end-diastole:
        // the keyframe takes each point's speckle from the end-diastolic point of its tissue.
        const usim::BeatingHeart& h = *m_heart;
        const double es = h.cycle().phaseAt(h.cycle().timing().ejectionEndS);
        const usim::Simulator& atEs = h.at(es);
        const anatomy::HeartMotion::Frame f = h.motion().frame(es);
        const anatomy::LabelVolume& ed = m_ed->patient().labels();
        std::vector<double> moved, missed;
        for (size_t i = 0; i < ed.voxels.size(); i += 7) {
            if (ed.voxels[i] != anatomy::labels::kMyocardium) continue;
            const int x = int(i % size_t(ed.dims.x())), y = int(i / size_t(ed.dims.x()) % size_t(ed.dims.y())),
                      z = int(i / (size_t(ed.dims.x()) * size_t(ed.dims.y())));
            const Vec3 p = ed.originMm + Vec3(x, y, z).cwiseProduct(ed.spacingMm);
            const Vec3 q = f.displace(p);
            moved.push_back((q - p).norm());
            missed.push_back((atEs.speckleSourceOf(q) - p).norm());
            QCOMPARE(m_ed->speckleSourceOf(q), q);  // the still heart's speckle is where it is
        }
        QVERIFY(moved.size() > 500);
        std::sort(moved.begin(), moved.end());
        std::sort(missed.begin(), missed.end());
        const double movedMedian = moved[moved.size() / 2], missed95 = missed[missed.size() * 95 / 100];
        qInfo("%zu myocardium points at ES: moved %.2f mm (median), speckle source off by %.2f mm (95th percentile), %.2f (median)",
              moved.size(), movedMedian, missed95, missed[missed.size() / 2]);
        QVERIFY(movedMedian > 3.0);
        QVERIFY(missed95 < 0.75);  // the 3 mm grid's interpolation, under two speckle cells
        // A flat box (no extent along an axis) still anchors its points, and outside a point is its own.
        const Vec3 lo(10, 20, 30);
        const usim::TissueAnchor flat(lo, lo + Vec3(6, 0, 6), usim::kTissueAnchorSpacingMm,
                                      [](const Vec3& q, const Vec3&) -> Vec3 { return q + Vec3(1, 0, 0); });
        const float inside[3] = {13, 20, 33}, outside[3] = {13, 25, 33};
        float e[3];
        flat.map(inside, e);
        QCOMPARE(e[0], 14.0f);
        QCOMPARE(e[1], 20.0f);
        flat.map(outside, e);
        QCOMPARE(e[0], 13.0f);
        QVERIFY_THROWS_EXCEPTION(Error, usim::TissueAnchor(lo, lo - Vec3(1, 0, 0), 3.0, [](const Vec3& q, const Vec3&) -> Vec3 { return q; }));
    }

    void phaseZeroIsTheStaticPatientAndKeyframesDoNotDependOnThreads() {
        const cv::Mat still = m_ed->renderBmode(m_me4ch, kSidePx, kSidePx, 3);
        QCOMPARE(cv::countNonZero(m_heart->at(0.0).renderBmode(m_me4ch, kSidePx, kSidePx, 3) != still), 0);
        const usim::BeatingHeart oneThread(m_ed, m_cohort->cardiacParameters(m_id), usim::kDefaultHeartKeyframes, 1);
        for (int k = 0; k < oneThread.keyframes(); ++k) QCOMPARE(oneThread.keyframePhase(k), m_heart->keyframePhase(k));
        for (double phase : {0.2, 0.5, 0.8}) {
            const cv::Mat a = m_heart->at(phase).renderBmode(m_me4ch, kSidePx, kSidePx, 3);
            const cv::Mat b = oneThread.at(phase).renderBmode(m_me4ch, kSidePx, kSidePx, 3);
            QCOMPARE(cv::countNonZero(a != b), 0);
        }
    }

    void aLoopOfOneCycleIsAnAnimatedPngThatPlaysAndCloses() {
        constexpr int kFrames = 16;
        std::vector<cv::Mat> loop;
        for (int i = 0; i < kFrames; ++i) loop.push_back(m_heart->at(double(i) / kFrames).renderBmode(m_me4ch, 128, 128, 0));
        const std::vector<unsigned char> png = usim::encodeAnimatedPng(loop, 50);
        const std::vector<cv::Mat> back = usim::decodeAnimatedPng(png);
        QCOMPARE(int(back.size()), kFrames);
        for (int i = 0; i < kFrames; ++i) QCOMPARE(cv::countNonZero(back[size_t(i)] != loop[size_t(i)]), 0);
        // The heart moves through the loop, and the loop has no jump: its last frame is no
        // further from its first than the largest step between neighbouring frames.
        double largestStep = 0;
        int moving = 0;
        for (int i = 1; i < kFrames; ++i) {
            const double d = cv::norm(loop[size_t(i)], loop[size_t(i - 1)], cv::NORM_L1);
            largestStep = std::max(largestStep, d);
            moving += d > 0;
        }
        QVERIFY2(moving >= usim::kDefaultHeartKeyframes - 1, qPrintable(QString::number(moving)));
        QVERIFY(cv::norm(loop.back(), loop.front(), cv::NORM_L1) <= largestStep);
        // A damaged file is refused, naming the problem; so are mismatched frames.
        std::vector<unsigned char> bad = png;
        bad[bad.size() / 2] ^= 0x55;
        QVERIFY_THROWS_EXCEPTION(Error, usim::decodeAnimatedPng(bad));
        QVERIFY_THROWS_EXCEPTION(Error, usim::decodeAnimatedPng(std::vector<unsigned char>(png.begin(), png.begin() + 40)));
        QVERIFY_THROWS_EXCEPTION(Error, usim::encodeAnimatedPng({loop[0], cv::Mat(64, 64, CV_8UC1, cv::Scalar(0))}, 50));
        QVERIFY_THROWS_EXCEPTION(Error, usim::encodeAnimatedPng({}, 50));
        QVERIFY_THROWS_EXCEPTION(Error, usim::encodeAnimatedPng(loop, 0));
        // A plain PNG is one frame.
        std::vector<unsigned char> single;
        QVERIFY(cv::imencode(".png", loop[3], single));
        QCOMPARE(int(usim::decodeAnimatedPng(single).size()), 1);
    }
};

QTEST_GUILESS_MAIN(TestBeatingHeart)
#include "test_beating_heart.moc"
