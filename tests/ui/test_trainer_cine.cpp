// The trainer's beating heart under Xvfb: the loop plays with the ECG strip, Space freezes it,
// the arrows step through the kept frames, Space or a probe move returns to live, the last cycle
// stores as a clip, and the box turns it off; the goal image loops with it or stays at end-diastole (test_real_input drives
// the same through XTest key events).
#include "anatomy/cohort.h"
#include "anatomy/nifti_io.h"
#include "env/patient_bank.h"
#include "probe/probe_state.h"
#include "ui/image_convert.h"
#include "ui/trainer_window.h"
#include "usim/beating_heart.h"
#include "usim/image_io.h"
#include "test_util.h"

#include <QStatusBar>
#include <QtTest/QtTest>

#include <memory>
#include <set>

using namespace teesim;

class TestTrainerCine : public QObject {
    Q_OBJECT
    std::shared_ptr<const env::PatientBank> m_bank;
    std::unique_ptr<ui::TrainerWindow> m_window;
    QTemporaryDir m_data;

private Q_SLOTS:
    static std::vector<cv::Mat> clipFrames(const QString& path) {
        QFile f(path);
        if (!f.open(QIODevice::ReadOnly)) return {};
        const QByteArray bytes = f.readAll();
        return usim::decodeAnimatedPng(std::vector<unsigned char>(bytes.begin(), bytes.end()));
    }

    void initTestCase() {
        QVERIFY(m_data.isValid());
        qputenv("XDG_DATA_HOME", m_data.path().toLocal8Bit());  // the clips folder
        auto cohort = anatomy::Cohort::byName("default");
        m_bank = std::make_shared<const env::PatientBank>(cohort);
        m_window = std::make_unique<ui::TrainerWindow>(m_bank, cohort->defaultPatientId());
        m_window->setHeartBeats(false);
        m_window->show();
        QTRY_VERIFY_WITH_TIMEOUT(m_window->patientReady() && m_window->showsCurrentState(), testing::kAsyncWaitMs);
    }

    void theHeartBeatsWithTheEcgAndFreezesForReview() {
        // The window opens still ("Beating heart" off here); ticked, the heart is built and beats.
        QVERIFY(!m_window->heartBeating());
        m_window->setHeartBeats(true);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->heartBeating(), 3 * testing::kAsyncWaitMs);  // the keyframes build in the background
        // The loop plays: with the probe still, the live image and the ECG marker move on
        // through the cycle's phases.
        const probe::ProbeState still = m_window->state();
        std::set<double> phases;
        std::set<qint64> images;
        QTRY_VERIFY_WITH_TIMEOUT((phases.insert(m_window->cardiacPhase()), images.insert(m_window->liveImage().cacheKey()),
                                  phases.size() >= 6 && images.size() >= 4),
                                 3 * testing::kAsyncWaitMs);
        QVERIFY(m_window->state() == still);
        QCOMPARE(m_window->ecgMarkerPhase(), m_window->cardiacPhase());
        // Space freezes the image; frozen, nothing moves.
        QTest::keyClick(m_window.get(), Qt::Key_Space);
        QVERIFY(m_window->frozen());
        QTRY_VERIFY_WITH_TIMEOUT(m_window->showsCurrentState(), testing::kAsyncWaitMs);
        const int kept = m_window->cineFrameCount();
        QVERIFY2(kept >= 4, qPrintable(QString::number(kept)));
        const QImage frozen = m_window->liveImage();
        const double frozenPhase = m_window->cardiacPhase();
        QTest::qWait(300);
        QVERIFY(m_window->liveImage() == frozen);
        QCOMPARE(m_window->cardiacPhase(), frozenPhase);
        // Left steps back through the kept frames (the ECG marker with them), Right forward.
        QCOMPARE(m_window->cineIndex(), kept - 1);
        bool earlierDiffers = false;
        for (int i = 1; i < kept && !earlierDiffers; ++i) {
            QTest::keyClick(m_window.get(), Qt::Key_Left);
            QCOMPARE(m_window->cineIndex(), kept - 1 - i);
            QCOMPARE(m_window->ecgMarkerPhase(), m_window->cardiacPhase());
            earlierDiffers = m_window->liveImage() != frozen;
        }
        QVERIFY(earlierDiffers);
        const int at = m_window->cineIndex();
        QTest::keyClick(m_window.get(), Qt::Key_Right);
        QCOMPARE(m_window->cineIndex(), at + 1);
        QVERIFY(m_window->state() == still);  // the arrows step the loop, not the probe
        // Space returns to live: the loop plays again.
        QTest::keyClick(m_window.get(), Qt::Key_Space);
        QVERIFY(!m_window->frozen());
        phases.clear();
        QTRY_VERIFY_WITH_TIMEOUT((phases.insert(m_window->cardiacPhase()), phases.size() >= 3), 3 * testing::kAsyncWaitMs);
        // Freezing, then moving the probe: live again at the new state.
        QTest::keyClick(m_window.get(), Qt::Key_Space);
        QVERIFY(m_window->frozen());
        QTest::keyClick(m_window.get(), Qt::Key_E);
        QVERIFY(!m_window->frozen());
        QVERIFY(!(m_window->state() == still));
        // Off: the still end-diastolic heart.
        m_window->setHeartBeats(false);
        QVERIFY(!m_window->heartBeating());
        QTRY_VERIFY_WITH_TIMEOUT(m_window->showsCurrentState() && m_window->cardiacPhase() == 0.0, testing::kAsyncWaitMs);
    }

    void aStoredLoopIsTheLastCycleUpToTheFrameShown() {
        m_window->setHeartBeats(true);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->heartBeating() && m_window->cineFrameCount() >= 12, 3 * testing::kAsyncWaitMs);
        // Live: the newest frames, as on screen, in the user's clips folder.
        const QString live = m_window->storeLoop();
        QVERIFY2(live.startsWith(m_data.path()), qPrintable(live));
        const std::vector<cv::Mat> frames = clipFrames(live);
        QCOMPARE(int(frames.size()), m_window->lastClip().frames);
        QVERIFY(frames.size() >= 2 && frames.size() <= size_t(m_window->cineFrameCount()));
        QCOMPARE(frames.back().cols, m_window->liveImage().width());
        int changes = 0;  // the heart moves through the clip
        for (size_t i = 1; i < frames.size(); ++i) changes += cv::norm(frames[i - 1], frames[i], cv::NORM_L1) > 0 ? 1 : 0;
        QVERIFY2(changes >= 2, qPrintable(QString::number(changes)));
        QVERIFY(m_window->lastClip().frameMs > 0);
        // Frozen and stepped back: the cycle ends at the frame shown.
        m_window->setFrozen(true);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->showsCurrentState(), testing::kAsyncWaitMs);
        m_window->stepCine(-3);
        const QString frozen = m_window->storeLoop();
        QVERIFY(!frozen.isEmpty() && frozen != live);
        const cv::Mat shown = ui::toMat(m_window->liveImage());
        QCOMPARE(cv::norm(clipFrames(frozen).back(), shown, cv::NORM_L1), 0.0);
        // A second clip of the same frames is a second file, never an overwrite.
        const QString again = m_window->storeLoop();
        QVERIFY(!again.isEmpty() && again != frozen && QFileInfo::exists(frozen));
        m_window->setFrozen(false);
        // The teaching overlay switched on mid-cycle: the clip is the cycle's frames since (one
        // format), not a refusal.
        m_window->setTeachingOverlay(true);
        std::set<qint64> coloured;
        QTRY_VERIFY_WITH_TIMEOUT((m_window->liveImage().isGrayscale() || (coloured.insert(m_window->liveImage().cacheKey()), true),
                                  coloured.size() >= 3),
                                 3 * testing::kAsyncWaitMs);
        const QString overlaid = m_window->storeLoop();
        QVERIFY2(!overlaid.isEmpty(), "no clip across the overlay's switch");
        QCOMPARE(clipFrames(overlaid).back().channels(), 3);
        m_window->setTeachingOverlay(false);
        // A still heart has no loop to store.
        m_window->setHeartBeats(false);
        QVERIFY(m_window->storeLoop().isEmpty());
    }

    void theGoalImageLoopsOrStaysAtEndDiastole() {
        // With the heart beating and a goal of this patient, the goal image beats with the live
        // image (one frame per keyframe, shown at the live phase); "Goal loops" off, it stays at
        // end-diastole while the live loop plays on; without a goal there is no loop.
        m_window->setHeartBeats(true);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->heartBeating(), 3 * testing::kAsyncWaitMs);
        m_window->selectGoal("me_2ch");
        QVERIFY(m_window->goalLoops());  // on by default
        QTRY_VERIFY_WITH_TIMEOUT(m_window->goalLoopFrames() == usim::kDefaultHeartKeyframes, 3 * testing::kAsyncWaitMs);
        std::set<qint64> goals;
        QTRY_VERIFY_WITH_TIMEOUT((goals.insert(m_window->goalImage().cacheKey()), goals.size() >= 3), 3 * testing::kAsyncWaitMs);
        m_window->setGoalLoops(false);
        QCOMPARE(m_window->goalLoopFrames(), 0);
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->goalImage().isNull(), testing::kAsyncWaitMs);
        const QImage ed = m_window->goalImage();
        std::set<double> phases;
        QTRY_VERIFY_WITH_TIMEOUT((phases.insert(m_window->cardiacPhase()), phases.size() >= 4), 3 * testing::kAsyncWaitMs);
        QVERIFY(m_window->goalImage() == ed);  // the live loop played on; the goal stayed
        // Frozen at end-diastole is the still heart's goal image.
        m_window->setHeartBeats(false);
        QTest::qWait(100);
        QVERIFY(m_window->goalImage() == ed);
        m_window->setHeartBeats(true);
        m_window->setGoalLoops(true);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->goalLoopFrames() == usim::kDefaultHeartKeyframes, 3 * testing::kAsyncWaitMs);
        m_window->selectGoal(QString());
        QCOMPARE(m_window->goalLoopFrames(), 0);
        m_window->setHeartBeats(false);
    }

    void anImportedHeartThatCannotBeatStaysStillAndSaysSo() {
        // A label map whose segmentation lacks the LV myocardium (its voxels unnamed heart tissue)
        // opens as the patient, but its heart cannot be animated: with "Beating heart" ticked the ECG
        // strip and the status bar say why, and the image stays still.
        QTemporaryDir dir;
        auto cohort = anatomy::Cohort::byName("default");
        anatomy::Phantom ph = cohort->phantom(cohort->split(anatomy::Split::Test).at(1).id);
        for (int k = 0; k < ph.volume.dims.z(); ++k)
            for (int j = 0; j < ph.volume.dims.y(); ++j)
                for (int i = 0; i < ph.volume.dims.x(); ++i)
                    if (ph.volume.at(i, j, k) == anatomy::labels::kMyocardium) ph.volume.at(i, j, k) = anatomy::labels::kHeartWall;
        const QString path = dir.filePath("no-myocardium.nii.gz");
        anatomy::writeNiftiLabels(path.toStdString(), ph.volume);
        anatomy::writeLandmarkSidecar(path.toStdString(), ph.landmarks);
        m_window->openNifti(path);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->patientName() == "no-myocardium.nii.gz" || !m_window->lastError().isEmpty(),
                                 3 * testing::kAsyncWaitMs);
        QVERIFY2(m_window->patientName() == "no-myocardium.nii.gz", qPrintable(m_window->lastError()));
        m_window->setHeartBeats(true);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->heartStillReason().contains("cannot beat"), 3 * testing::kAsyncWaitMs);
        QVERIFY2(m_window->heartStillReason().contains("heart_myocardium"), qPrintable(m_window->heartStillReason()));
        QVERIFY(m_window->statusBar()->currentMessage().contains("cannot beat"));
        QVERIFY(!m_window->heartBeating());
        QCOMPARE(m_window->cineFrameCount(), 0);
        QVERIFY(m_window->storeLoop().isEmpty());  // no loop to store
        m_window->setHeartBeats(false);
    }
};

QTEST_MAIN(TestTrainerCine)
#include "test_trainer_cine.moc"
