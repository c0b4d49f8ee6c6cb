// Tests of the echo machine's knobs on a cohort patient's ME 4CH view: each knob changes the
// image the way it does on a machine (depth shows deeper structures, a higher frequency loses
// the far field and resolves finer speckle, the TGC pots gain their own depths, gain brightens,
// a lower dynamic range raises the contrast, a narrower sector scans faster), a reconfigured
// simulator or beating heart rebuilds nothing and renders as a fresh one, and knobs outside the
// machine's ranges are refused by name.
#include "usim/beating_heart.h"
#include "usim/simulator.h"

#include "anatomy/cohort.h"
#include "common/error.h"
#include "views/view_planner.h"

#include <QtTest/QtTest>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <memory>

using namespace teesim;
using namespace teesim::usim;

namespace {
constexpr int kSidePx = 192;
constexpr int kFinePx = 512;

// Pixels of the sector (non-zero mask) between two depths, mm.
cv::Mat depthBand(const SimulatorConfig& c, double fromMm, double toMm) {
    const SectorLayout L = SectorLayout::make(c.sector, kSidePx, kSidePx);
    cv::Mat mask(kSidePx, kSidePx, CV_8UC1, cv::Scalar(0));
    for (int y = 0; y < kSidePx; ++y)
        for (int x = 0; x < kSidePx; ++x) {
            double xm, dm;
            L.pixelToPlane(x, y, xm, dm);
            const double r = std::hypot(xm, dm);
            if (r >= fromMm && r < toMm && L.insideSector(c.sector, x, y)) mask.at<uint8_t>(y, x) = 255;
        }
    return mask;
}

double meanIn(const cv::Mat& image, const cv::Mat& mask) { return cv::mean(image, mask)[0]; }

// The deepest pixel of the heart's chambers and walls (labels 3..8), mm from the apex.
double deepestHeartMm(const cv::Mat& labels, const SimulatorConfig& c) {
    const SectorLayout L = SectorLayout::make(c.sector, kSidePx, kSidePx);
    double deepest = 0;
    for (int y = 0; y < labels.rows; ++y)
        for (int x = 0; x < labels.cols; ++x) {
            const int l = labels.at<uint8_t>(y, x);
            if (l < anatomy::labels::kAtriumLeft || l > anatomy::labels::kHeartWall) continue;
            double xm, dm;
            L.pixelToPlane(x, y, xm, dm);
            deepest = std::max(deepest, std::hypot(xm, dm));
        }
    return deepest;
}

// The speckle's fineness: of the image's texture inside a mask (its variation about a mean over
// kTextureSigmaPx), the share finer than kFineSigmaPx. The finer the speckle, the larger.
constexpr double kTextureSigmaPx = 8, kFineSigmaPx = 1.5;
double fineShare(const cv::Mat& image, const cv::Mat& mask) {
    cv::Mat f, coarse, fine;
    image.convertTo(f, CV_32F);
    cv::GaussianBlur(f, coarse, cv::Size(), kTextureSigmaPx);
    cv::GaussianBlur(f, fine, cv::Size(), kFineSigmaPx);
    const cv::Mat texture = f - coarse, detail = f - fine;
    cv::Mat eroded;
    cv::erode(mask, eroded, cv::Mat(), cv::Point(-1, -1), int(kTextureSigmaPx));  // away from the tissue's edges
    return cv::mean(detail.mul(detail), eroded)[0] / cv::mean(texture.mul(texture), eroded)[0];
}

} // namespace

class TestImaging : public QObject {
    Q_OBJECT
    std::shared_ptr<anatomy::Cohort> m_cohort = anatomy::Cohort::byName("default");
    std::shared_ptr<const Simulator> m_sim;
    probe::ImagePlane m_me4ch;

    cv::Mat bmode(const SimulatorConfig& c) const { return m_sim->withConfig(c)->renderBmode(m_me4ch, kSidePx, kSidePx, 3); }

private Q_SLOTS:
    void initTestCase() {
        auto patient = m_cohort->patient(m_cohort->defaultPatientId());
        m_sim = std::make_shared<const Simulator>(patient);
        const views::ViewPlanner planner(*patient);
        const views::PlannedView pv = planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_4ch"));
        QVERIFY(pv.ok());
        m_me4ch = planner.kinematics().forward(pv.state).plane;
    }

    void theSameKnobsRenderTheSameImage() {
        const UltrasoundImage a = m_sim->render(m_me4ch, kSidePx, kSidePx, 3), b = m_sim->withConfig(m_sim->config())->render(m_me4ch, kSidePx, kSidePx, 3);
        QCOMPARE(cv::norm(a.bmode, b.bmode, cv::NORM_L1), 0.0);
        QCOMPARE(cv::norm(a.labels, b.labels, cv::NORM_L1), 0.0);
    }

    void deeperDepthShowsDeeperStructures() {
        SimulatorConfig shallow, deep;
        shallow.sector.depthMm = 80;
        deep.sector.depthMm = 160;
        const double a = deepestHeartMm(m_sim->withConfig(shallow)->renderLabels(m_me4ch, kSidePx, kSidePx), shallow);
        const double b = deepestHeartMm(m_sim->withConfig(deep)->renderLabels(m_me4ch, kSidePx, kSidePx), deep);
        qInfo("deepest heart pixel: %.1f mm at 80 mm depth, %.1f mm at 160 mm", a, b);
        QVERIFY(a <= 80.5 && a > 70);  // the heart fills the shallow sector to its bottom
        QVERIFY(b > 100);              // the apex lies deeper than the shallow sector reaches
    }

    void aHigherFrequencyLosesTheFarFieldAndResolvesFinerSpeckle() {
        // The far field at 180 mm; the speckle of the tissue (not the blood) at 60 mm on a
        // 512-pixel image (0.17 mm pixels, finer than the pulse and the speckle at any frequency).
        SimulatorConfig c, close;
        c.sector.depthMm = 180;
        close.sector.depthMm = 60;
        const cv::Mat near = depthBand(c, 15, 60), far = depthBand(c, 140, 180);
        const cv::Mat closeLabels = m_sim->withConfig(close)->renderLabels(m_me4ch, kFinePx, kFinePx);
        const cv::Mat tissue = (closeLabels == anatomy::labels::kSoftTissue) | (closeLabels == anatomy::labels::kMyocardium) |
                               (closeLabels == anatomy::labels::kHeartWall) | (closeLabels == anatomy::labels::kEsophagus);
        double farOverNear[3], grain[3];
        for (int i = 0; i < 3; ++i) {
            c.sector.frequencyMhz = close.sector.frequencyMhz = knobs::kFrequenciesMhz[size_t(i)];
            const cv::Mat img = bmode(c);
            farOverNear[i] = meanIn(img, far) / meanIn(img, near);
            grain[i] = fineShare(m_sim->withConfig(close)->renderBmode(m_me4ch, kFinePx, kFinePx, 3), tissue);
            qInfo("%.1f MHz: far/near brightness %.3f, fine share of the speckle %.3f", c.sector.frequencyMhz, farOverNear[i], grain[i]);
        }
        QVERIFY(farOverNear[2] < 0.85 * std::min(farOverNear[0], farOverNear[1]));
        QVERIFY(grain[2] > grain[1] && grain[1] > grain[0] && grain[2] > 1.4 * grain[0]);
    }

    void theTgcPotsGainTheirOwnDepths() {
        SimulatorConfig plain, farPot, nearPot;
        farPot.echo.tgcBandsDb[kTgcBands - 1] = 15;
        nearPot.echo.tgcBandsDb[0] = 15;
        const cv::Mat a = bmode(plain), f = bmode(farPot), n = bmode(nearPot);
        const double depth = plain.sector.depthMm;
        // The last pot reaches from the seventh band's centre (13/16 of the depth) down.
        const cv::Mat above = depthBand(plain, 0, 0.75 * depth), bottom = depthBand(plain, 0.92 * depth, depth);
        QCOMPARE(cv::norm(a, f, cv::NORM_L1, above), 0.0);
        QVERIFY(meanIn(f, bottom) > meanIn(a, bottom) + 10);
        const cv::Mat top = depthBand(plain, 5, 0.06 * depth), below = depthBand(plain, 0.25 * depth, depth);
        QVERIFY(meanIn(n, top) > meanIn(a, top) + 10);
        QCOMPARE(cv::norm(a, n, cv::NORM_L1, below), 0.0);
        // The pots are recorded, and read back.
        const Json j = farPot.toJson();
        QCOMPARE(j.at("echo").at("tgc_bands_db").size(), size_t(kTgcBands));
        QVERIFY(SimulatorConfig::fromJson(j, "t").echo.tgcBandsDb == farPot.echo.tgcBandsDb);
        QVERIFY(!plain.toJson().at("echo").contains("tgc_bands_db"));  // older files read as before
    }

    void gainBrightensAndALowerDynamicRangeRaisesTheContrast() {
        SimulatorConfig plain, bright, narrow, wide;
        bright.echo.gainDb = 10;
        narrow.echo.dynamicRangeDb = 35;
        wide.echo.dynamicRangeDb = 85;
        const cv::Mat sector = depthBand(plain, 5, plain.sector.depthMm);
        QVERIFY(meanIn(bmode(bright), sector) > meanIn(bmode(plain), sector) + 20);
        cv::Scalar m, sdNarrow, sdWide;
        cv::meanStdDev(bmode(narrow), m, sdNarrow, sector);
        cv::meanStdDev(bmode(wide), m, sdWide, sector);
        QVERIFY(sdNarrow[0] > 1.3 * sdWide[0]);
    }

    void aNarrowerSectorScansFasterAndShowsLess() {
        SimulatorConfig wide, narrow, deep;
        narrow.sector.sectorAngleDeg = 30;
        deep.sector.depthMm = 200;
        // One line per pulse, each waiting for the echo from the full depth: 128 lines at 140 mm.
        QCOMPARE(wide.sector.frameRateHz(), kSpeedOfSoundMmPerS / (2 * 140.0 * 128));
        QVERIFY(narrow.sector.frameRateHz() > 2.5 * wide.sector.frameRateHz());
        QVERIFY(deep.sector.frameRateHz() < wide.sector.frameRateHz());
        // The sector's area in mm² (each fills the image as well as its shape allows): a third.
        auto areaMm2 = [&](const SimulatorConfig& c) {
            const double mm = SectorLayout::make(c.sector, kSidePx, kSidePx).mmPerPixel;
            return cv::countNonZero(depthBand(c, 0, c.sector.depthMm)) * mm * mm;
        };
        QVERIFY(areaMm2(narrow) < 0.4 * areaMm2(wide));
    }

    void aBeatingHeartTakesTheKnobs() {
        const BeatingHeart heart(m_sim, m_cohort->cardiacParameters(m_cohort->defaultPatientId()), 2);
        SimulatorConfig c;
        c.sector.depthMm = 100;
        c.sector.frequencyMhz = 7;
        const auto tuned = heart.withConfig(c);
        QCOMPARE(tuned->keyframes(), heart.keyframes());
        for (int k = 0; k < heart.keyframes(); ++k) {
            const double phase = heart.keyframePhase(k);
            QCOMPARE(tuned->at(phase).config().sector.depthMm, 100.0);
            const cv::Mat a = tuned->at(phase).renderBmode(m_me4ch, kSidePx, kSidePx, 1);
            const cv::Mat b = heart.at(phase).withConfig(c)->renderBmode(m_me4ch, kSidePx, kSidePx, 1);
            QCOMPARE(cv::norm(a, b, cv::NORM_L1), 0.0);
        }
    }

    void knobsOutsideTheMachineAreRefusedByName() {
        auto refused = [](const SimulatorConfig& c, const char* knob) {
            try {
                knobs::check(c, "test");
            } catch (const Error& e) {
                return std::string(e.what()).find(knob) != std::string::npos;
            }
            return false;
        };
        SimulatorConfig c;
        knobs::check(c);  // the defaults are a machine's
        SimulatorConfig d = c;
        d.sector.depthMm = 250;
        QVERIFY(refused(d, "depth"));
        d = c, d.sector.frequencyMhz = 6;
        QVERIFY(refused(d, "frequency"));
        d = c, d.sector.sectorAngleDeg = 20;
        QVERIFY(refused(d, "sector width"));
        d = c, d.echo.gainDb = 40;
        QVERIFY(refused(d, "gain"));
        d = c, d.echo.dynamicRangeDb = 20;
        QVERIFY(refused(d, "dynamic range"));
        d = c, d.echo.tgcBandsDb[3] = 25;
        QVERIFY(refused(d, "tgc_bands_db"));
        QVERIFY_THROWS_EXCEPTION(Error, m_sim->withConfig(d));
        // A malformed record of the pots.
        Json j = c.toJson();
        j["echo"]["tgc_bands_db"] = Json::array({1, 2, 3});
        QVERIFY_THROWS_EXCEPTION(Error, SimulatorConfig::fromJson(j, "t"));
        const Json r = knobs::record(c);
        QCOMPARE(r.at("frame_rate_hz").get<double>(), c.sector.frameRateHz());
        QCOMPARE(r.at("depth_mm").get<double>(), 140.0);
    }
};

QTEST_APPLESS_MAIN(TestImaging)
#include "test_imaging.moc"
