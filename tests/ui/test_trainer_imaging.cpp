// The trainer's echo machine knobs under Xvfb: each control changes the live image the way it
// does on a machine (the depth and its true scale, a higher frequency losing the far field, gain
// brightening, a far TGC pot brightening only the far field), the header shows the values, the
// beating heart takes them, an attempt stores them, Reset returns to the bank's settings and
// knobs outside the machine are refused; a caliper reads true distances (test_real_input drives
// the knobs' keys and the calipers through XTest).
#include "anatomy/cohort.h"
#include "common/error.h"
#include "env/patient_bank.h"
#include "ui/mmode_strip.h"
#include "ui/sector_view.h"
#include "ui/trainer_window.h"
#include "usim/simulator.h"
#include "test_util.h"

#include <QCheckBox>
#include <QComboBox>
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
