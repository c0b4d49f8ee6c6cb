// The trainer's echo machine knobs under Xvfb: each control changes the live image the way it
// does on a machine (the depth and its true scale, a higher frequency losing the far field, gain
// brightening, a far TGC pot brightening only the far field), the header shows the values, the
// beating heart takes them, an attempt stores them, Reset returns to the bank's settings and
// knobs outside the machine are refused; a caliper reads true distances, zoomed too; a trace
// reads its area and stored LV traces give the EF (test_real_input drives the knobs' keys, the
// calipers, the trace and the wheel's zoom through XTest).
#include "anatomy/cohort.h"
#include "common/error.h"
#include "env/patient_bank.h"
#include "ui/mmode_strip.h"
#include "ui/sector_view.h"
#include "ui/trainer_window.h"
#include "usim/measurements.h"
#include "usim/simulator.h"
#include "test_util.h"

#include <QCheckBox>
#include <QComboBox>
#include <QLabel>
#include <QStatusBar>
#include <QPushButton>
#include <QSlider>
#include <QtMath>
#include <QtTest/QtTest>

#include <memory>
#include <set>

using namespace teesim;

namespace {
// The live image's mean grey between two depths (mm), inside its sector.
double meanBetween(const QImage& image, const usim::SectorConfig& sector, double fromMm, double toMm) {
    const QImage g = image.convertToFormat(QImage::Format_Grayscale8);
    const usim::SectorLayout L = usim::SectorLayout::make(sector, g.width(), g.height());
    double sum = 0;
    int n = 0;
    for (int y = 0; y < g.height(); ++y)
        for (int x = 0; x < g.width(); ++x) {
            double xm, dm;
            L.pixelToPlane(x, y, xm, dm);
            const double r = std::hypot(xm, dm);
            if (r < fromMm || r >= toMm || !L.insideSector(sector, x, y)) continue;
            sum += qGray(g.pixel(x, y)), ++n;
        }
    return n ? sum / n : 0;
}
} // namespace

class TestTrainerImaging : public QObject {
    Q_OBJECT
    std::shared_ptr<const env::PatientBank> m_bank;
    std::unique_ptr<ui::TrainerWindow> m_window;
    ui::SectorView* m_live = nullptr;

    // The live image once it shows the knobs now set at the probe's state.
    QImage settled() {
        [&] { QTRY_VERIFY_WITH_TIMEOUT(m_window->showsCurrentImaging() && m_window->showsCurrentState(), testing::kAsyncWaitMs); }();
        return m_window->liveImage();
    }
    template <class T>
    T* control(const char* name) {
        T* c = m_window->findChild<T*>(name);
        if (!c) qFatal("no control %s", name);
        return c;
    }

private Q_SLOTS:
    void initTestCase() {
        auto cohort = anatomy::Cohort::byName("default");
        m_bank = std::make_shared<const env::PatientBank>(cohort);
        m_window = std::make_unique<ui::TrainerWindow>(m_bank, cohort->defaultPatientId());
        m_window->setHeartBeats(false);
        m_window->show();
        QTRY_VERIFY_WITH_TIMEOUT(m_window->patientReady() && m_window->showsCurrentState(), testing::kAsyncWaitMs);
        m_live = m_window->findChild<ui::SectorView*>("live_view");
        QVERIFY(m_live);
    }

    void theHeaderShowsTheMachinesSettings() {
        QVERIFY(m_window->imaging().toJson() == m_bank->simulatorConfig().toJson());
        QCOMPARE(m_live->header(), QStringLiteral("5 MHz · FR 43 Hz · D 14.0 cm · G 0 dB · DR 55 dB"));
        // An attempt made without touching a knob stores the defaults.
        QVERIFY(m_window->controller().imagingRecord() == usim::knobs::record(m_bank->simulatorConfig()));
    }

    void theDepthKnobSetsTheSectorAndItsTrueScale() {
        control<QSlider>("imaging_depth")->setValue(80);
        QCOMPARE(m_window->imaging().sector.depthMm, 80.0);
        const QImage shallow = settled();
        QCOMPARE(m_live->depthMm(), 80.0);
        const double mmShallow = m_live->mmPerPixel();
        QCOMPARE(mmShallow, usim::SectorLayout::make(m_window->imaging().sector, shallow.width(), shallow.height()).mmPerPixel);
        control<QSlider>("imaging_depth")->setValue(160);
        settled();
        QCOMPARE(m_live->depthMm(), 160.0);
        QVERIFY(std::abs(m_live->mmPerPixel() / mmShallow - 2.0) < 0.02);  // the same image shows twice the depth
        QVERIFY(m_live->header().contains("D 16.0 cm"));
        QVERIFY(m_live->header().contains("FR 38 Hz"));  // the deeper the sector, the lower the frame rate
    }

    void aHigherFrequencyLosesTheFarField() {
        auto* frequency = control<QComboBox>("imaging_frequency");
        control<QSlider>("imaging_depth")->setValue(200);
        double farOverNear[2];
        for (int i : {0, 1}) {
            frequency->setCurrentIndex(frequency->findData(i == 0 ? 3.5 : 7.0));
            const QImage img = settled();
            const usim::SectorConfig& sector = m_window->imaging().sector;
            farOverNear[i] = meanBetween(img, sector, 160, 200) / meanBetween(img, sector, 15, 60);
        }
        qInfo("far/near brightness: %.3f at 3.5 MHz, %.3f at 7 MHz (%dx%d)", farOverNear[0], farOverNear[1], m_window->liveImage().width(),
              m_window->liveImage().height());
        QVERIFY(farOverNear[1] < 0.85 * farOverNear[0]);
        QVERIFY(m_live->header().startsWith("7 MHz"));
        frequency->setCurrentIndex(frequency->findData(5.0));
        control<QSlider>("imaging_depth")->setValue(140);
        settled();
    }

    void gainAndTheTgcPotsBrightenWhereTheyShould() {
        const usim::SectorConfig sector = m_window->imaging().sector;
        const QImage before = m_window->liveImage();
        QTest::keyClick(m_window.get(), Qt::Key_Up);  // the gain key: +2 dB
        QCOMPARE(m_window->imaging().echo.gainDb, 2.0);
        const QImage brighter = settled();
        QVERIFY(meanBetween(brighter, sector, 5, 140) > meanBetween(before, sector, 5, 140) + 3);
        QTest::keyClick(m_window.get(), Qt::Key_Down);
        const QImage plain = settled();
        control<QSlider>("imaging_tgc_7")->setValue(15);
        QCOMPARE(m_window->imaging().echo.tgcBandsDb[7], 15.0);
        const QImage far = settled();
        qInfo("bottom band: %.1f -> %.1f with the far pot at +15 dB; top %.1f -> %.1f", meanBetween(plain, sector, 0.92 * 140, 140),
              meanBetween(far, sector, 0.92 * 140, 140), meanBetween(plain, sector, 5, 0.7 * 140), meanBetween(far, sector, 5, 0.7 * 140));
        QVERIFY(meanBetween(far, sector, 0.92 * 140, 140) > meanBetween(plain, sector, 0.92 * 140, 140) + 10);
        QCOMPARE(meanBetween(far, sector, 5, 0.7 * 140), meanBetween(plain, sector, 5, 0.7 * 140));
    }

    void theBeatingHeartAndTheAttemptTakeTheKnobs() {
        control<QSlider>("imaging_depth")->setValue(100);
        settled();
        QVERIFY(m_window->controller().imagingRecord() == usim::knobs::record(m_window->imaging()));
        QCOMPARE(m_window->controller().imagingRecord().at("depth_mm").get<double>(), 100.0);
        m_window->setHeartBeats(true);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->heartBeating(), 3 * testing::kAsyncWaitMs);
        std::set<double> phases;
        QTRY_VERIFY_WITH_TIMEOUT((phases.insert(m_window->cardiacPhase()), phases.size() >= 4), 3 * testing::kAsyncWaitMs);
        QCOMPARE(m_live->depthMm(), 100.0);  // the loop's frames at the knob's depth
        m_window->setHeartBeats(false);
        settled();
    }

    void aCaliperAlongTheSectorReadsItsDepth() {
        // The sector's radius is its depth: a caliper from the apex to the sector's foot on its
        // centre line (found in the image, where gain lights every pixel of the sector) reads it
        // within 1 mm, at two depths. The clicks are mouse events at the widget's pixels.
        control<QCheckBox>("imaging_calipers")->setChecked(true);
        QVERIFY(m_live->measuring());
        for (double depth : {140.0, 80.0}) {
            usim::SimulatorConfig c = m_window->imaging();
            c.sector.depthMm = depth;
            c.echo.gainDb = usim::knobs::kMaxGainDb;
            c.echo.dynamicRangeDb = usim::knobs::kMaxDynamicRangeDb;
            m_window->setImaging(c);
            const QImage img = settled().convertToFormat(QImage::Format_Grayscale8);
            const int x = img.width() / 2;
            int top = -1, foot = -1;
            for (int y = 0; y < img.height(); ++y)
                if (qGray(img.pixel(x, y)) > 0) foot = y, top = top < 0 ? y : top;
            QVERIFY(top >= 0 && foot > top);
            const QRect target = m_live->imageRect();
            const double scale = double(target.width()) / img.width();
            auto widgetOfRow = [&](int row) { return QPoint(target.left() + int((x + 0.5) * scale), target.top() + int((row + 0.5) * scale)); };
            QTest::mouseClick(m_live, Qt::LeftButton, Qt::NoModifier, widgetOfRow(top));
            QTest::mouseClick(m_live, Qt::LeftButton, Qt::NoModifier, widgetOfRow(foot));
            QCOMPARE(int(m_live->caliperEnds().size()), 2);
            const double mm = m_live->caliperMm().value();
            qInfo("depth %.0f mm: the caliper reads %.2f mm (%dx%d image on %dx%d screen pixels)", depth, mm, img.width(), img.height(),
                  target.width(), target.height());
            QVERIFY(std::abs(mm - depth) <= 1.0);
            QVERIFY(m_window->statusBar()->currentMessage().startsWith("Caliper: "));
        }
        control<QCheckBox>("imaging_calipers")->setChecked(false);
        QVERIFY(m_live->caliperEnds().empty() && !m_live->measuring());
    }

    void aZoomedCaliperReadsTheSectorsTrueSize() {
        // Zoomed ×1.25 into a 60° sector 80 mm deep (gain lighting every pixel of it), the sector
        // is found on the screen: across a row, its lit span runs between its edges, ±y·tan 30°
        // at that row's depth y; down the span's middle, its lowest lit pixel is the foot, 80 mm
        // from the apex. A caliper across the span (2·y·tan 30°) and one from the span's middle
        // down to the foot (80 − y), each clicked at its screen pixels, together give the sector's
        // depth within 1 mm.
        control<QCheckBox>("imaging_calipers")->setChecked(true);
        usim::SimulatorConfig c = m_window->imaging();
        c.sector.depthMm = 80;
        c.sector.sectorAngleDeg = 60;
        c.echo.gainDb = usim::knobs::kMaxGainDb;
        c.echo.dynamicRangeDb = usim::knobs::kMaxDynamicRangeDb;
        m_window->setImaging(c);
        settled();
        m_live->setZoom(1.25, QPointF(0, 50));
        QCOMPARE(m_live->zoom(), 1.25);
        const int side = m_live->renderSide(ui::TrainerWindow::kMinImageSize, ui::TrainerWindow::kMaxImageSize);
        QTRY_VERIFY_WITH_TIMEOUT(m_live->image().width() == side, testing::kAsyncWaitMs);  // the region at its own resolution
        QVERIFY(m_window->controller().imagingRecord().at("zoom").get<double>() == 1.25);
        const QImage shot = m_live->grab().toImage();
        const QRect target = m_live->imageRect();
        auto lit = [&](int x, int y) { return qGray(shot.pixel(x, y)) > 0; };
        const int row = target.top() + target.height() * 7 / 20;  // below the dial and the zoom's label
        int left = -1, right = -1;
        for (int x = target.left(); x <= target.right(); ++x)
            if (lit(x, row)) right = x, left = left < 0 ? x : left;
        QVERIFY(left > target.left() && right < target.right());  // both edges on the screen
        const int middle = (left + right) / 2;
        int foot = row;
        for (int y = row; y <= target.bottom(); ++y)
            if (lit(middle, y)) foot = y;
        QVERIFY(foot < target.bottom());  // the foot on the screen
        auto caliper = [&](QPoint a, QPoint b) {
            QTest::mouseClick(m_live, Qt::LeftButton, Qt::NoModifier, a);
            QTest::mouseClick(m_live, Qt::LeftButton, Qt::NoModifier, b);
            return m_live->caliperMm().value();
        };
        const double across = caliper(QPoint(left, row), QPoint(right, row)), down = caliper(QPoint(middle, row), QPoint(middle, foot));
        const double depth = down + across / (2 * std::tan(qDegreesToRadians(30.0)));
        qInfo("zoom 1.25: %.2f mm across the sector, %.2f mm down to its foot: the sector %.2f mm deep (its depth: 80 mm)", across, down, depth);
        QVERIFY(std::abs(depth - 80) <= 1.0);
        m_live->setZoom(1);
        QVERIFY(!m_window->controller().imagingRecord().contains("zoom"));
        control<QCheckBox>("imaging_calipers")->setChecked(false);
        m_window->setImaging(m_bank->simulatorConfig());
        settled();
    }

    void aTraceMeasuresItsAreaAndTheEfComesFromStoredTraces() {
        // Trace: four clicks and a double-click on the last corner (as X delivers one: a press,
        // then the double-click) lay a 20 x 20 mm square on the live image; the area reads 4 cm².
        // The calipers' box and the trace's exclude each other.
        control<QCheckBox>("imaging_calipers")->setChecked(true);
        control<QCheckBox>("imaging_trace")->setChecked(true);
        QVERIFY(!control<QCheckBox>("imaging_calipers")->isChecked() && m_live->tool() == ui::SectorView::Tool::Trace);
        const std::vector<QPointF> square = {{-10, 40}, {10, 40}, {10, 60}, {-10, 60}};
        for (const QPointF& corner : square) QTest::mouseClick(m_live, Qt::LeftButton, Qt::NoModifier, m_live->widgetAt(corner).toPoint());
        QVERIFY(!m_live->traceAreaCm2());
        QTest::mouseDClick(m_live, Qt::LeftButton, Qt::NoModifier, m_live->widgetAt(square.back()).toPoint());
        QVERIFY(m_live->traceFinished());
        QVERIFY2(m_live->trace().size() == 4, qPrintable(QString::number(m_live->trace().size())));
        const double cm2 = m_live->traceAreaCm2().value();
        // Clicks land on whole screen pixels: each side is true within one pixel's mm.
        const QPoint centre = m_live->widgetAt(QPointF(0, 50)).toPoint();
        const double mmPerScreenPx = m_live->planeAt(centre + QPoint(1, 0))->x() - m_live->planeAt(centre)->x();
        qInfo("the traced square: %.3f cm² (%.2f mm per screen pixel)", cm2, mmPerScreenPx);
        QVERIFY(std::abs(cm2 - 4.0) <= 2 * 20 * mmPerScreenPx / 100);
        QVERIFY(m_window->statusBar()->currentMessage().startsWith("Area: "));
        // The EF: a larger outline stored at end-diastole, a smaller one at end-systole (the 4CH
        // pair: single plane), then the 2CH pair (biplane), the volumes those of the traces laid.
        using Slot = ui::TrainerWindow::EfSlot;
        QVERIFY(!m_window->efResult());
        auto traceCavity = [&](double halfWidthMm, double lengthMm) {
            const std::vector<QPointF> cavity = {{-halfWidthMm, 30}, {-halfWidthMm, 30 + lengthMm / 2}, {0, 30 + lengthMm},
                                                 {halfWidthMm, 30 + lengthMm / 2}, {halfWidthMm, 30}};
            for (const QPointF& p : cavity) QTest::mouseClick(m_live, Qt::LeftButton, Qt::NoModifier, m_live->widgetAt(p).toPoint());
            QTest::mouseDClick(m_live, Qt::LeftButton, Qt::NoModifier, m_live->widgetAt(cavity.back()).toPoint());
            QVERIFY(m_live->traceFinished());
        };
        // The volumes the measurement package gives for the traces as laid (clicks land on whole
        // screen pixels).
        std::vector<std::vector<usim::measure::PlanePoint>> laid;
        auto keep = [&] {
            laid.emplace_back();
            for (const QPointF& q : m_live->trace()) laid.back().emplace_back(q.x(), q.y());
        };
        auto discs = [&](size_t i) { return usim::measure::discProfile(laid[i], usim::measure::tracedLongAxis(laid[i])); };
        traceCavity(20, 60);
        keep();
        control<QPushButton>("ef_store_0")->click();
        QVERIFY(!m_window->efResult());  // the end-systolic trace is missing
        traceCavity(14, 50);
        keep();
        QVERIFY(m_window->storeEfTrace(Slot::FourChamberEs));
        const auto single = m_window->efResult();
        QVERIFY(single && !single->biplane);
        QCOMPARE(single->endDiastolicMl, usim::measure::singlePlaneVolumeMl(discs(0)));
        QCOMPARE(single->endSystolicMl, usim::measure::singlePlaneVolumeMl(discs(1)));
        QVERIFY(single->endDiastolicMl > single->endSystolicMl && single->ejectionFractionPercent > 30 && single->ejectionFractionPercent < 70);
        traceCavity(18, 60);
        keep();
        QVERIFY(m_window->storeEfTrace(Slot::TwoChamberEd));
        traceCavity(10, 50);
        keep();
        QVERIFY(m_window->storeEfTrace(Slot::TwoChamberEs));
        const auto biplane = m_window->efResult();
        QVERIFY(biplane && biplane->biplane);
        QCOMPARE(biplane->endDiastolicMl, usim::measure::biplaneVolumeMl(discs(0), discs(2)));
        QCOMPARE(biplane->endSystolicMl, usim::measure::biplaneVolumeMl(discs(1), discs(3)));
        qInfo("single plane EF %.1f %%, biplane %.1f %% (EDV %.1f ml, ESV %.1f ml)", single->ejectionFractionPercent,
              biplane->ejectionFractionPercent, biplane->endDiastolicMl, biplane->endSystolicMl);
        QVERIFY(biplane->ejectionFractionPercent > single->ejectionFractionPercent + 5);  // the 2CH outline shrinks far more
        QVERIFY(control<QLabel>("ef_result")->text().startsWith("Biplane: EDV"));
        control<QPushButton>("ef_clear")->click();
        QVERIFY(!m_window->efResult());
        control<QCheckBox>("imaging_trace")->setChecked(false);
        QVERIFY(m_live->trace().empty() && m_live->tool() == ui::SectorView::Tool::None);
    }

    void theMmodeSweepsItsCursorsLineAndMeasuresDepthAndTime() {
        // With the heart beating, M-mode writes a column per frame shown: the brightness along
        // the cursor, which a click on the live image sets. Two clicks on the sweep read the
        // depth and the time between them.
        auto* strip = m_window->findChild<ui::MmodeStrip*>("mmode");
        QVERIFY(strip && strip->isHidden());
        m_window->setHeartBeats(true);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->heartBeating(), 3 * testing::kAsyncWaitMs);
        QTest::keyClick(m_window.get(), Qt::Key_M);
        QVERIFY(m_window->mmodeOn() && strip->isVisible());
        // The cursor through a point 20 mm right of the centre line at 60 mm depth.
        QTest::mouseClick(m_live, Qt::LeftButton, Qt::NoModifier, m_live->widgetAt(QPointF(20, 60)).toPoint());
        QVERIFY2(std::abs(strip->cursorDeg() - qRadiansToDegrees(std::atan2(20.0, 60.0))) < 1.0, qPrintable(QString::number(strip->cursorDeg())));
        QTRY_VERIFY_WITH_TIMEOUT(strip->columnsWritten() >= 40, 3 * testing::kAsyncWaitMs);
        // The heart moves under the cursor: the columns of one cycle are not all alike.
        const QImage sweep = strip->sweep();
        int differing = 0;
        for (int c = 1; c < 40; ++c) {
            int diff = 0;
            for (int r = 0; r < ui::MmodeStrip::kSamples; ++r) diff += std::abs(int(sweep.constScanLine(r)[c]) - int(sweep.constScanLine(r)[c - 1]));
            differing += diff > ui::MmodeStrip::kSamples;  // more than a grey level a row
        }
        QVERIFY2(differing >= 10, qPrintable(QString::number(differing)));
        // Measuring: 20 mm apart in depth, 10 columns apart in time.
        QTest::mouseClick(strip, Qt::LeftButton, Qt::NoModifier, strip->widgetAt(5, 30).toPoint());
        QTest::mouseClick(strip, Qt::LeftButton, Qt::NoModifier, strip->widgetAt(15, 50).toPoint());
        const auto m = strip->measurement();
        QVERIFY(m.has_value());
        const double rowMm = strip->depthMm() / strip->height();  // a widget pixel's depth
        QVERIFY2(std::abs(m->first - 20.0) <= 2 * rowMm, qPrintable(QString::number(m->first)));
        QVERIFY(m->second > 0.1 && m->second < 2.0);  // 10 frames at 30-ish frames/s
        QTest::keyClick(m_window.get(), Qt::Key_M);
        QVERIFY(!m_window->mmodeOn() && strip->isHidden());
        m_window->setHeartBeats(false);
        settled();
    }

    void resetReturnsToTheBankAndBadKnobsAreRefused() {
        const usim::SimulatorConfig before = m_window->imaging();
        usim::SimulatorConfig bad = before;
        bad.sector.depthMm = 300;
        QVERIFY_THROWS_EXCEPTION(Error, m_window->setImaging(bad));
        QVERIFY(m_window->imaging().toJson() == before.toJson());
        QTest::mouseClick(control<QPushButton>("imaging_reset"), Qt::LeftButton);
        QVERIFY(m_window->imaging().toJson() == m_bank->simulatorConfig().toJson());
        QCOMPARE(control<QSlider>("imaging_depth")->value(), 140);
        QCOMPARE(control<QSlider>("imaging_tgc_7")->value(), 0);
        settled();
        QCOMPARE(m_live->depthMm(), 140.0);
    }
};

QTEST_MAIN(TestTrainerImaging)
#include "test_trainer_imaging.moc"
