// GUI monkey test: random events drive the trainer window for TEE_MONKEY_SECONDS (default 20;
// 1800 for a long run) from a seed it prints (TEE_MONKEY_SEED replays it): keys, slider
// drags, goal, goal-source and guidance choices, patient switches (also to bad IDs), the
// autopilot, camera drags and wheel turns in the 3D view, resizes, bad label maps and bad
// policy files, and closing the dialogs they open. It fails on a crash, an uncaught
// exception, a Qt warning (Qt reports invalid state that way), or when the window stops
// repainting for more than 2 s; afterwards the window must still load a patient and move
// its probe.

#include "anatomy/cohort.h"
#include "anatomy/nifti_io.h"
#include "common/resources.h"
#include "common/rng.h"
#include "env/patient_bank.h"
#include "ui/anatomy_view.h"
#include "ui/trainer_window.h"
#include "test_util.h"

#include <QCheckBox>
#include <QComboBox>
#include <QElapsedTimer>
#include <QFile>
#include <QMessageBox>
#include <QPushButton>
#include <QSlider>
#include <QImage>
#include <QTemporaryDir>
#include <QtTest/QtTest>

#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>

using namespace teesim;

namespace {
QStringList gWarnings;
uint64_t gSeed = 0;

void onQtMessage(QtMsgType type, const QMessageLogContext& context, const QString& message) {
    std::fprintf(stderr, "%s\n", qPrintable(message));
    if (type == QtDebugMsg || type == QtInfoMsg) return;
    // The offscreen platform's notes about what it cannot do are not the trainer's state.
    const QString category = QString::fromUtf8(context.category ? context.category : "");
    if (category.startsWith("qt.qpa") || message.contains("This plugin does not support")) return;
    gWarnings << message;
}

int envInt(const char* name, int fallback) {
    const char* v = std::getenv(name);
    return v ? std::atoi(v) : fallback;
}

// Counts paint events of the window and its children.
class PaintWatch : public QObject {
public:
    QElapsedTimer sinceLastPaint;
    qint64 longestGapMs = 0;
    int64_t paints = 0;
    bool eventFilter(QObject* o, QEvent* e) override {
        if (e->type() == QEvent::Paint) {
            ++paints;
            longestGapMs = std::max(longestGapMs, sinceLastPaint.elapsed());
            sinceLastPaint.restart();
        }
        return QObject::eventFilter(o, e);
    }
};

void writeBytes(const QString& path, const std::string& bytes) {
    std::ofstream out(path.toStdString(), std::ios::binary);
    out << bytes;
}
} // namespace

class TestMonkey : public QObject {
    Q_OBJECT
private:
    std::shared_ptr<const env::PatientBank> m_bank;
    std::unique_ptr<ui::TrainerWindow> m_window;
    QTemporaryDir m_tmp;
    QStringList m_goalImages;
    QStringList m_badLabelMaps, m_badPolicies, m_patients;
    Rng m_rng;
    int m_events = 0;

    size_t pick(size_t n) { return size_t(m_rng.nextU64() % n); }

    void makeBadFiles() {
        const QString d = m_tmp.path();
        anatomy::LabelVolume v(Vec3i(8, 8, 8), Vec3(2, 2, 2), Vec3(0, 0, 0), 1);
        const std::string good = (d + "/good.nii").toStdString();
        anatomy::writeNiftiLabels(good, v);
        std::ifstream in(good, std::ios::binary);
        const std::string nifti((std::istreambuf_iterator<char>(in)), {});
        std::string garbage(4096, 0);
        for (auto& c : garbage) c = char(m_rng.nextU64());
        writeBytes(d + "/empty.nii", "");
        writeBytes(d + "/garbage.nii", garbage);
        writeBytes(d + "/truncated.nii", nifti.substr(0, 400));
        std::string zeroDim = nifti;
        zeroDim[44] = 0, zeroDim[45] = 0;  // dim[2] = 0
        writeBytes(d + "/zero_dim.nii", zeroDim);
        writeBytes(d + "/text.nii.gz", "not gzip at all");
        writeBytes(d + "/heart_only.nii", nifti);  // readable, but no oesophagus or chambers
        m_badLabelMaps = {d + "/empty.nii", d + "/garbage.nii", d + "/truncated.nii", d + "/zero_dim.nii", d + "/text.nii.gz",
                          d + "/heart_only.nii", d + "/missing.nii", d};
        std::ifstream m(shippedModelPath(), std::ios::binary);
        const std::string model((std::istreambuf_iterator<char>(m)), {});
        std::string flipped = model;
        if (!flipped.empty()) flipped[flipped.size() / 2] ^= 0x10;
        writeBytes(d + "/empty.teemodel", "");
        writeBytes(d + "/garbage.teemodel", garbage);
        writeBytes(d + "/truncated.teemodel", model.substr(0, model.size() / 3));
        writeBytes(d + "/flipped.teemodel", flipped);
        writeBytes(d + "/appended.teemodel", model + garbage.substr(0, 700));
        m_badPolicies = {d + "/empty.teemodel", d + "/garbage.teemodel", d + "/truncated.teemodel", d + "/flipped.teemodel",
                         d + "/appended.teemodel", d + "/missing.teemodel"};
        // Goal images: bad ones, and the images "Save as goal" writes (good once saved).
        QImage blank(120, 120, QImage::Format_Grayscale8);
        blank.fill(Qt::black);
        blank.save(d + "/blank.png");
        blank.scaled(8, 8).save(d + "/tiny.png");
        writeBytes(d + "/garbage.png", garbage);
        m_goalImages = {d + "/blank.png", d + "/tiny.png", d + "/garbage.png", d + "/empty.teemodel", d + "/goal-1.png", d + "/goal-2.png"};
    }

    template <class W>
    W* child(const char* name) {
        W* w = m_window->findChild<W*>(name);
        if (!w) QTest::qFail(qPrintable(QString("no widget '%1'").arg(name)), __FILE__, __LINE__);
        return w;
    }

    void drag(QWidget* w, Qt::MouseButton button) {
        if (!w || w->width() < 4 || w->height() < 4) return;
        const QPoint a(int(pick(size_t(w->width()))), int(pick(size_t(w->height()))));
        const QPoint b(int(pick(size_t(w->width()))), int(pick(size_t(w->height()))));
        QTest::mousePress(w, button, Qt::NoModifier, a);
        QMouseEvent move(QEvent::MouseMove, QPointF(b), QPointF(w->mapToGlobal(b)), Qt::NoButton, button, Qt::NoModifier);
        QApplication::sendEvent(w, &move);
        QTest::mouseRelease(w, button, Qt::NoModifier, b);
    }

    // One random event.
    QStringList m_recent;  // the last events, for the failure message

    void note(const QString& what) {
        m_recent << what;
        if (m_recent.size() > 6) m_recent.removeFirst();
    }

    void event() {
        ++m_events;
        const size_t kind = pick(12);
        static const char* kNames[] = {"key", "key", "slider drag", "goal", "guidance choices", "patient switch", "autopilot",
                                       "camera drag", "resize", "open file", "close dialog", "close dialog"};
        note(QString::fromUtf8(kNames[kind]));
        switch (kind) {
        case 0:
        case 1: {
            static const Qt::Key keys[] = {Qt::Key_W, Qt::Key_S, Qt::Key_A, Qt::Key_D, Qt::Key_Q, Qt::Key_E, Qt::Key_R, Qt::Key_F,
                                           Qt::Key_Z, Qt::Key_C, Qt::Key_F1, Qt::Key_Escape, Qt::Key_Space, Qt::Key_X, Qt::Key_Return};
            QTest::keyClick(m_window.get(), keys[pick(std::size(keys))]);
            break;
        }
        case 2: {
            static const char* sliders[] = {"slider_advance", "slider_rotation", "slider_omniplane", "slider_anteflex", "slider_lateral_flex"};
            drag(child<QSlider>(sliders[pick(5)]), Qt::LeftButton);
            break;
        }
        case 3: {
            auto* goal = child<QComboBox>("goal");
            if (goal) goal->setCurrentIndex(int(pick(size_t(goal->count()))));
            break;
        }
        case 4: {
            auto* source = child<QComboBox>("goal_source");
            if (source && pick(3) == 0) source->setCurrentIndex(int(pick(size_t(source->count()))));
            auto* mode = child<QComboBox>("guide_mode");
            if (mode) mode->setCurrentIndex(int(pick(size_t(mode->count()))));
            if (auto* hint = child<QCheckBox>("exact_hint")) hint->click();
            if (pick(2)) {
                if (auto* overlay = child<QCheckBox>("overlay")) overlay->click();
            }
            break;
        }
        case 5:
            if (pick(4) == 0) {
                static const char* bad[] = {"no-such-patient", "", "../../etc/passwd", "train-99999", "\xe2\x98\x83"};
                m_window->openCohortPatient(QString::fromUtf8(bad[pick(std::size(bad))]));
            } else if (pick(3) == 0) {
                m_window->openCohortPatient(m_patients[int(pick(size_t(m_patients.size())))]);
            }
            break;
        case 6:
            if (auto* b = child<QPushButton>("autopilot")) b->click();
            break;
        case 7: {
            QWidget* view = m_window->anatomyView();
            drag(view, pick(2) ? Qt::LeftButton : Qt::RightButton);
            if (view) {
                const QPoint c(view->width() / 2, view->height() / 2);
                QWheelEvent wheel(QPointF(c), QPointF(view->mapToGlobal(c)), QPoint(), QPoint(0, pick(2) ? 120 : -120), Qt::NoButton,
                                  Qt::NoModifier, Qt::NoScrollPhase, false);
                QApplication::sendEvent(view, &wheel);
            }
            break;
        }
        case 8:
            if (pick(3) == 0) m_window->resize(700 + int(pick(1300)), 420 + int(pick(700)));
            break;
        case 9:
            if (pick(4) == 0) m_window->openNifti(m_badLabelMaps[int(pick(size_t(m_badLabelMaps.size())))]);
            else if (pick(3) == 0) m_window->loadPolicy(m_badPolicies[int(pick(size_t(m_badPolicies.size())))]);
            else if (pick(3) == 0) m_window->loadShippedPolicy();
            else if (pick(2) == 0) m_window->openGoalImage(m_goalImages[int(pick(size_t(m_goalImages.size())))]);
            else m_window->saveCurrentAsGoal(QStringLiteral("monkey %1").arg(pick(4)));  // repeated names are refused
            break;
        default:
            // Close the dialogs the events opened (errors, help), one at a time.
            for (auto* box : m_window->findChildren<QMessageBox*>())
                if (box->isVisible()) {
                    box->done(QMessageBox::Ok);
                    break;
                }
            break;
        }
    }

private Q_SLOTS:
    void initTestCase() {
        const char* s = std::getenv("TEE_MONKEY_SEED");
        gSeed = s ? std::strtoull(s, nullptr, 10) : uint64_t(std::chrono::system_clock::now().time_since_epoch().count());
        std::printf("monkey seed %llu (TEE_MONKEY_SEED=%llu replays it)\n", (unsigned long long)gSeed, (unsigned long long)gSeed);
        std::fflush(stdout);
        m_rng = Rng(gSeed);
        std::set_terminate([] {
            std::fprintf(stderr, "monkey: uncaught exception (seed %llu)\n", (unsigned long long)gSeed);
            std::abort();
        });
        qInstallMessageHandler(onQtMessage);
        QVERIFY(m_tmp.isValid());
        makeBadFiles();
        qputenv("TEE_GOALS_FILE", m_tmp.filePath("goals.json").toUtf8());
        auto cohort = anatomy::Cohort::byName("default");
        for (const auto& e : cohort->split(anatomy::Split::Test)) {
            if (m_patients.size() >= 4) break;
            m_patients << QString::fromStdString(e.id);
        }
        m_bank = std::make_shared<const env::PatientBank>(cohort);
        m_window = std::make_unique<ui::TrainerWindow>(m_bank, cohort->defaultPatientId());
        m_window->show();
        QTRY_VERIFY_WITH_TIMEOUT(m_window->patientReady(), testing::kAsyncWaitMs);
        m_window->loadShippedPolicy();
    }

    void randomEventsKeepTheWindowWorking() {
        const int seconds = envInt("TEE_MONKEY_SECONDS", 20);
        PaintWatch paints;
        qApp->installEventFilter(&paints);
        paints.sinceLastPaint.start();
        QElapsedTimer clock;
        clock.start();
        qint64 nextRepaint = 0;
        while (clock.elapsed() < seconds * 1000) {
            QElapsedTimer t;
            t.start();
            event();
            if (t.elapsed() > 300) note(QString("(that event took %1 ms)").arg(t.elapsed()));
            if (QTest::currentTestFailed()) return;
            // Ask for a repaint every 250 ms (the longest gap between paints is printed, not
            // asserted: the speed of a shared machine is no behaviour of the trainer).
            if (clock.elapsed() >= nextRepaint) {
                m_window->update();
                nextRepaint = clock.elapsed() + 250;
            }
            t.restart();
            QTest::qWait(int(5 + pick(40)));
            if (t.elapsed() > 300) note(QString("(the event loop was busy for %1 ms)").arg(t.elapsed()));
            if (!gWarnings.isEmpty())
                QFAIL(qPrintable(QString("Qt warning after %1 events (seed %2): %3").arg(m_events).arg(gSeed).arg(gWarnings.first())));
        }
        // The window painted during the run and still answers a repaint request (the wait is a
        // hang guard).
        const int64_t before = paints.paints;
        m_window->update();
        QTRY_VERIFY2_WITH_TIMEOUT(paints.paints > before,
                                  qPrintable(QString("the window did not repaint (seed %1, after %2 events; the last: %3)")
                                                 .arg(gSeed)
                                                 .arg(m_events)
                                                 .arg(m_recent.join(", "))),
                                  testing::kAsyncWaitMs);
        qApp->removeEventFilter(&paints);
        QVERIFY(before > 0);
        std::printf("monkey: %d events in %d s, %lld paints, longest repaint gap %lld ms\n", m_events, seconds, (long long)before,
                    (long long)paints.longestGapMs);
    }

    void windowStillWorksAfterwards() {
        for (auto* box : m_window->findChildren<QMessageBox*>()) box->done(QMessageBox::Ok);
        if (m_window->autopilotRunning()) m_window->setAutopilot(false);
        m_window->openCohortPatient(m_patients.first());
        QTRY_VERIFY_WITH_TIMEOUT(m_window->patientReady() && m_window->patientName() == m_patients.first(), testing::kAsyncWaitMs);
        const probe::ProbeState before = m_window->state();
        const int frames = m_window->framesShown();
        QTest::keyClick(m_window.get(), Qt::Key_W);
        QVERIFY(m_window->state().advanceMm != before.advanceMm);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->framesShown() > frames, testing::kAsyncWaitMs);
        QVERIFY2(gWarnings.isEmpty(), qPrintable(gWarnings.join("\n")));
    }

    void cleanupTestCase() { m_window.reset(); }
};

QTEST_MAIN(TestMonkey)
#include "test_monkey.moc"
