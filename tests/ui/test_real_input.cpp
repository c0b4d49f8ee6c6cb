// The trainer's first minute as a new user lives it: the real tee-trainer binary on its own
// X server (Xvfb, 1700x800), driven with real key presses and mouse clicks sent through the X
// server (xdotool, XTest), so focus and event routing are those a user meets. The window's
// state comes from tee-trainer --ui-state. A failing step saves a screenshot of the screen
// beside the test (real-input-<step>.png) and names it.

#include "common/json_util.h"
#include "usim/image_io.h"

#include <QDir>
#include <QElapsedTimer>
#include <QFile>
#include <QImage>
#include <QProcess>
#include <QStandardPaths>
#include <QTemporaryDir>
#include <QThread>
#include <QtTest>

#include <X11/Xlib.h>
#include <X11/Xutil.h>

#include <functional>

using teesim::Json;

// A step's check: on failure a screenshot of the screen and the window's last state join the message.
#define CHECK_STEP(condition, step, what)                            \
    do {                                                             \
        if (!(condition)) QFAIL(qPrintable(failure((step), (what)))); \
    } while (false)

namespace {
constexpr int kScreenWidthPx = 1700, kScreenHeightPx = 800;  // the screen the first minute is lived on
constexpr int kStartTimeoutMs = 240000;   // a patient generated, the model loaded, the first frame shown
constexpr int kStepTimeoutMs = 20000;     // a key's or a click's effect shown
constexpr int kAutopilotTimeoutMs = 120000;
constexpr int kPollMs = 25;
} // namespace

class RealInputTest : public QObject {
    Q_OBJECT

    QTemporaryDir m_dir;
    QProcess m_xvfb, m_app;
    QString m_display, m_xdotool;
    QSize m_screen{kScreenWidthPx, kScreenHeightPx};
    Json m_state;

    QString statePath() const { return m_dir.filePath("ui-state.json"); }

    Json readState() const {
        QFile f(statePath());
        if (!f.open(QIODevice::ReadOnly)) return Json();
        try {
            return Json::parse(f.readAll().toStdString());
        } catch (const std::exception&) {
            return Json();  // never torn (atomic writes), but be safe
        }
    }

    // Polls the state until `ready` holds or the deadline passes; m_state is the last read.
    bool waitFor(const std::function<bool(const Json&)>& ready, int timeoutMs) {
        QElapsedTimer clock;
        clock.start();
        while (true) {
            m_state = readState();
            if (!m_state.is_null() && ready(m_state)) return true;
            if (clock.elapsed() > timeoutMs || m_app.state() != QProcess::Running) return false;
            QThread::msleep(kPollMs);
        }
    }

    // Runs xdotool on the test's display; its standard output.
    QString xdoOutput(const QStringList& args, bool* ok = nullptr) {
        QProcess p;
        QProcessEnvironment env = QProcessEnvironment::systemEnvironment();
        env.insert("DISPLAY", m_display);
        p.setProcessEnvironment(env);
        p.start(m_xdotool, args);
        const bool done = p.waitForFinished(30000) && p.exitCode() == 0;
        if (ok) *ok = done;
        if (!done) qWarning("xdotool %s: %s", qPrintable(args.join(' ')), p.readAllStandardError().constData());
        return QString::fromUtf8(p.readAllStandardOutput()).trimmed();
    }
    void xdo(const QStringList& args) {
        bool ok = false;
        xdoOutput(args, &ok);
        QVERIFY2(ok, qPrintable("xdotool " + args.join(' ') + " failed"));
    }
    // A click at the middle of a widget's rectangle on the screen ([x, y, w, h]).
    void click(const Json& rect) {
        QVERIFY2(rect.is_array() && rect.size() == 4, rect.dump().c_str());
        const int x = rect[0].get<int>() + rect[2].get<int>() / 2, y = rect[1].get<int>() + rect[3].get<int>() / 2;
        xdo({"mousemove", "--sync", QString::number(x), QString::number(y)});
        xdo({"click", "1"});
    }
    void keys(const QStringList& names) { xdo(QStringList{"key", "--delay", "80"} + names); }
    void type(const QString& text) { xdo({"type", "--delay", "80", text}); }

    // The whole screen, read from the X server, as a PNG beside the test.
    QString screenshot(const QString& step) {
        const QString path = QDir::current().filePath("real-input-" + step + ".png");
        Display* d = XOpenDisplay(m_display.toLatin1().constData());
        if (!d) return "(no screenshot: cannot open " + m_display + ")";
        const Window root = DefaultRootWindow(d);
        const int w = m_screen.width(), h = m_screen.height();
        XImage* img = XGetImage(d, root, 0, 0, unsigned(w), unsigned(h), AllPlanes, ZPixmap);
        QString result = "(no screenshot: XGetImage failed)";
        if (img) {
            QImage out(w, h, QImage::Format_RGB32);
            for (int y = 0; y < h; ++y)
                for (int x = 0; x < w; ++x) out.setPixel(x, y, uint(XGetPixel(img, x, y)) | 0xff000000u);
            XDestroyImage(img);
            result = out.save(path) ? path : "(no screenshot: cannot write " + path + ")";
        }
        XCloseDisplay(d);
        return result;
    }
    QString failure(const QString& step, const QString& what) {
        return what + "; screenshot: " + screenshot(step) + "; last state: " + QString::fromStdString(m_state.dump());
    }

    double probe(int dof) const { return m_state.at("probe").at(size_t(dof)).get<double>(); }

    // Xvfb with a screen of `size`, the trainer on it (default patient, shipped model) with its
    // first frame shown, and the X input focus on its window (what a window manager does).
    void launch(QSize size) {
        stop();
        m_screen = size;
        m_xdotool = QStandardPaths::findExecutable("xdotool");
        QVERIFY2(!m_xdotool.isEmpty(), "xdotool is missing: packaging/install-deps.sh installs it");
        const QString xvfb = QStandardPaths::findExecutable("Xvfb");
        QVERIFY2(!xvfb.isEmpty(), "Xvfb is missing: packaging/install-deps.sh installs it");
        m_xvfb.start(xvfb, {"-displayfd", "1", "-nolisten", "tcp", "-screen", "0", QString("%1x%2x24").arg(size.width()).arg(size.height())});
        QVERIFY2(m_xvfb.waitForStarted(10000), "cannot start Xvfb");
        QElapsedTimer clock;
        clock.start();
        while (!m_xvfb.canReadLine() && clock.elapsed() < 30000) m_xvfb.waitForReadyRead(500);
        const QString number = QString::fromLatin1(m_xvfb.readLine()).trimmed();
        QVERIFY2(!number.isEmpty(), "Xvfb named no display");
        m_display = ":" + number;

        QFile::remove(statePath());
        QProcessEnvironment env = QProcessEnvironment::systemEnvironment();
        env.insert("DISPLAY", m_display);
        env.insert("QT_QPA_PLATFORM", "xcb");
        env.insert("HOME", m_dir.path());
        env.insert("XDG_DATA_HOME", m_dir.filePath("data"));
        env.insert("XDG_CONFIG_HOME", m_dir.filePath("config"));
        env.insert("TEE_PROGRESS_DB", m_dir.filePath("progress.sqlite"));
        env.insert("TEE_GOALS_FILE", m_dir.filePath("goals.json"));
        m_app.setProcessEnvironment(env);
        m_app.setProcessChannelMode(QProcess::ForwardedChannels);
        m_app.start(QStringLiteral(TEE_TRAINER_EXE), {"--ui-state", statePath()});
        QVERIFY2(m_app.waitForStarted(10000), "cannot start tee-trainer");
        CHECK_STEP(waitFor([](const Json& s) { return s["patient_ready"].get<bool>() && s["frames"].get<int>() > 0 && s["policy"].get<bool>(); },
                         kStartTimeoutMs), "start", "the trainer did not show its first frame with the shipped model");
        const QString window = xdoOutput({"search", "--sync", "--name", "TEE navigation trainer"}).split('\n').value(0);
        QVERIFY2(!window.isEmpty(), "the trainer's window is not on the X server");
        xdo({"windowfocus", "--sync", window});
    }

    void stop() {
        if (m_app.state() == QProcess::Running) {
            m_app.terminate();
            if (!m_app.waitForFinished(20000)) m_app.kill();
        }
        if (m_xvfb.state() == QProcess::Running) {
            m_xvfb.terminate();
            m_xvfb.waitForFinished(10000);
        }
    }

    // The guidance panel and the Autopilot button are wholly shown, apart, and the window is
    // inside the screen.
    void checkLayout(const QString& step) {
        QVERIFY(waitFor([](const Json& s) { return !s["widgets"]["guidance"].is_null(); }, kStepTimeoutMs));
        for (const char* w : {"guidance", "autopilot", "live_view", "goal_view"})
            CHECK_STEP(m_state["wholly_shown"][w].get<bool>(), step, QString(w) + " is cut off");
        const Json& g = m_state["widgets"]["guidance"];
        const Json& a = m_state["widgets"]["autopilot"];
        const Json& win = m_state["window"];
        const QRect guidance(g[0], g[1], g[2], g[3]), autopilot(a[0], a[1], a[2], a[3]), window(win[0], win[1], win[2], win[3]);
        CHECK_STEP(!guidance.intersects(autopilot), step, "the Autopilot button covers the guidance panel");
        CHECK_STEP(QRect(QPoint(0, 0), m_screen).contains(window), step, "the window is larger than the screen");
    }

private Q_SLOTS:
    void initTestCase() {
        QVERIFY(m_dir.isValid());
        launch({kScreenWidthPx, kScreenHeightPx});
        if (QTest::currentTestFailed()) return;
    }

    void cleanupTestCase() { stop(); }

    void theProbeKeysWorkAtStart() {
        QVERIFY(waitFor([](const Json&) { return true; }, kStepTimeoutMs));
        CHECK_STEP(!m_state["focus_in_text"].get<bool>(), "start-focus", "the keyboard focus starts in a text field");
        const double omniplane = probe(2);
        keys({"e", "e", "e"});
        CHECK_STEP(waitFor([&](const Json& s) { return s["probe"][2].get<double>() > omniplane + 1e-6; }, kStepTimeoutMs), "keys-at-start", "E did not turn the omniplane at start");
    }

    void pickingAGoalWithTheMouseStartsTheGuidance() {
        QVERIFY(waitFor([](const Json& s) { return !s["widgets"]["goal"].is_null(); }, kStepTimeoutMs));
        click(m_state["widgets"]["goal"]);
        CHECK_STEP(waitFor([](const Json& s) { return s["goal_menu"].contains("me_2ch"); }, kStepTimeoutMs), "goal-menu", "the goal menu did not open with ME 2CH in it");
        click(m_state["goal_menu"]["me_2ch"]);
        CHECK_STEP(waitFor([](const Json& s) { return s["goal"] == "me_2ch"; }, kStepTimeoutMs), "goal-pick", "clicking ME 2CH did not choose it");
        const bool shown = waitFor(
            [](const Json& s) { return s["guidance"]["arrows"].get<bool>() || s["guidance"]["hold_still"].get<bool>(); }, kStepTimeoutMs);
        CHECK_STEP(shown, "goal-guidance", "no arrows (or hold still) after picking the goal");
        if (waitFor([](const Json& s) { return s["anatomy_ready"].get<bool>(); }, kStepTimeoutMs))
            screenshot("me_2ch-picked");  // the README's picture of the window at 1700x800
        CHECK_STEP(!m_state["focus_in_text"].get<bool>(), "goal-focus", "picking a goal put the focus in a text field");
        const double omniplane = probe(2);
        keys({"e"});
        CHECK_STEP(waitFor([&](const Json& s) { return s["probe"][2].get<double>() > omniplane + 1e-6; }, kStepTimeoutMs), "keys-after-goal", "E did not turn the omniplane after picking a goal");
    }

    void theGuidancePanelIsWhollyShown() { checkLayout("layout-1700x800"); }

    void theSpaceBarFreezesTheBeatingHeartAndTheArrowsStepThroughIt() {
        // The loop plays once the heart is built: the phase on screen moves on by itself.
        CHECK_STEP(waitFor([](const Json& s) { return s["heart"]["beating"].get<bool>(); }, 3 * kStepTimeoutMs), "heart-built",
                   "the heart did not start beating");
        const double phase = m_state["heart"]["phase"].get<double>();
        CHECK_STEP(waitFor([&](const Json& s) { return s["heart"]["phase"].get<double>() != phase; }, kStepTimeoutMs), "heart-beats",
                   "the cardiac phase on screen did not move");
        screenshot("heart-beating");
        keys({"space"});
        CHECK_STEP(waitFor([](const Json& s) { return s["heart"]["frozen"].get<bool>(); }, kStepTimeoutMs), "freeze",
                   "Space did not freeze the image");
        const int index = m_state["heart"]["cine_index"].get<int>();
        CHECK_STEP(index >= 1, "freeze-kept", "fewer than two frames kept for review");
        keys({"Left", "Left"});
        CHECK_STEP(waitFor([&](const Json& s) { return s["heart"]["cine_index"].get<int>() == index - 2; }, kStepTimeoutMs), "cine-step",
                   "Left did not step back through the kept frames");
        CHECK_STEP(m_state["heart"]["ecg_phase"].get<double>() == m_state["heart"]["phase"].get<double>(), "cine-ecg",
                   "the ECG marker is not at the frame's phase");
        keys({"space"});
        CHECK_STEP(waitFor([](const Json& s) { return !s["heart"]["frozen"].get<bool>(); }, kStepTimeoutMs), "unfreeze",
                   "Space did not return to live");
        // P stores the last heart cycle as an animated PNG (the README's loop of the live view).
        CHECK_STEP(waitFor([](const Json& s) { return s["heart"]["cine_ms"].get<long>() > s["heart"]["cycle_ms"].get<long>(); }, 3 * kStepTimeoutMs),
                   "cine-refill", "the loop kept less than a heart cycle after returning to live");
        keys({"p"});
        CHECK_STEP(waitFor([](const Json& s) { return s["heart"].contains("clip"); }, kStepTimeoutMs), "store-loop", "P did not store the loop");
        const Json clip = m_state["heart"]["clip"];
        QFile file(QString::fromStdString(clip["path"].get<std::string>()));
        QVERIFY2(file.open(QIODevice::ReadOnly), qPrintable("the stored clip cannot be read: " + file.fileName()));
        const QByteArray bytes = file.readAll();
        const std::vector<cv::Mat> frames = teesim::usim::decodeAnimatedPng(std::vector<unsigned char>(bytes.begin(), bytes.end()));
        QCOMPARE(int(frames.size()), clip["frames"].get<int>());
        int changes = 0;  // the heart moves through the clip (its ends, a cycle apart, may show the same keyframe)
        for (size_t i = 1; i < frames.size(); ++i) changes += cv::norm(frames[i - 1], frames[i], cv::NORM_L1) > 0 ? 1 : 0;
        QVERIFY2(changes >= 3, qPrintable(QString("the clip's frames change %1 times").arg(changes)));
        // One heart cycle: the frames span the cycle, less at most the interval of one frame or two
        // (the stored delay is the mean interval in whole milliseconds: half a millisecond a frame).
        const long frameMs = clip["frame_ms"].get<long>(), cycleMs = m_state["heart"]["cycle_ms"].get<long>();
        const long spanMs = long(frames.size() - 1) * frameMs, roundingMs = long(frames.size()) / 2 + 1;
        QVERIFY2(frameMs > 0 && spanMs <= cycleMs + roundingMs && spanMs >= cycleMs - 3 * frameMs - roundingMs,
                 qPrintable(QString("%1 frames of %2 ms for a %3 ms cycle").arg(frames.size()).arg(frameMs).arg(cycleMs)));
        QFile::remove(QDir::current().filePath("real-input-live-loop.png"));
        QVERIFY(file.copy(QDir::current().filePath("real-input-live-loop.png")));
    }

    void theMachinesKnobsAndTheCalipersAnswerTheirKeys() {
        // Page Down deepens the sector, T steps the transmit frequency, Up raises the gain: the
        // header shows each, and the keys leave the probe where it is.
        const Json before = m_state["imaging"];
        const double advance = probe(0);
        keys({"Next", "t", "Up"});
        CHECK_STEP(waitFor(
                       [&](const Json& s) {
                           const Json& i = s["imaging"];
                           return i["depth_mm"].get<double>() == before["depth_mm"].get<double>() + 10 && i["frequency_mhz"].get<double>() == 7.0 &&
                                  i["gain_db"].get<double>() == before["gain_db"].get<double>() + 2;
                       },
                       kStepTimeoutMs),
                   "knob-keys", "Page Down, T and Up did not turn the depth, frequency and gain knobs");
        const std::string header = m_state["imaging"]["header"];
        CHECK_STEP(header.find("7 MHz") == 0 && header.find("D 15.0 cm") != std::string::npos, "knob-header", "the image header does not show the knobs");
        QCOMPARE(probe(0), advance);
        screenshot("knobs-turned");
        keys({"Prior", "t", "t", "Down"});  // back: 14 cm, 3.5 then 5 MHz, 0 dB
        CHECK_STEP(waitFor([&](const Json& s) { return s["imaging"]["header"] == before["header"]; }, kStepTimeoutMs), "knob-keys-back",
                   "Page Up, T and Down did not turn the knobs back");
        // K: calipers; two clicks on the live image measure between them.
        keys({"k"});
        CHECK_STEP(waitFor([](const Json& s) { return s["calipers"]["measuring"].get<bool>(); }, kStepTimeoutMs), "calipers-on", "K did not turn the calipers on");
        const Json image = m_state["calipers"]["image_rect"];  // where the sector is drawn, screen pixels
        const int cx = image[0].get<int>() + image[2].get<int>() / 2, top = image[1].get<int>(), height = image[3].get<int>();
        for (int y : {top + height / 4, top + 3 * height / 4}) {
            xdo({"mousemove", "--sync", QString::number(cx), QString::number(y)});
            xdo({"click", "1"});
        }
        CHECK_STEP(waitFor([](const Json& s) { return s["calipers"]["ends"].get<int>() == 2 && s["calipers"]["mm"].is_number(); }, kStepTimeoutMs),
                   "calipers-measure", "two clicks on the live image did not measure a distance");
        CHECK_STEP(m_state["calipers"]["mm"].get<double>() > 10, "calipers-mm", "the caliper's distance is implausibly short");
        screenshot("caliper");
        // M: the M-mode display sweeps the beating heart along its cursor.
        keys({"m"});
        CHECK_STEP(waitFor([](const Json& s) { return s["mmode"]["on"].get<bool>() && s["mmode"]["columns"].get<int>() >= 20; }, kStepTimeoutMs),
                   "mmode", "M did not start the M-mode sweep");
        screenshot("mmode");
        keys({"m"});
        CHECK_STEP(waitFor([](const Json& s) { return !s["mmode"]["on"].get<bool>(); }, kStepTimeoutMs), "mmode-off", "M did not end the M-mode");
        // The knobs on their tab, then back to the probe's.
        click(m_state["tabs"]["Imaging"]);
        CHECK_STEP(waitFor([](const Json& s) { return s["tab"] == "Imaging"; }, kStepTimeoutMs), "imaging-tab", "a click did not open the Imaging tab");
        screenshot("imaging-tab");
        click(m_state["tabs"]["Probe & guidance"]);
        CHECK_STEP(waitFor([](const Json& s) { return s["tab"] == "Probe & guidance"; }, kStepTimeoutMs), "probe-tab", "a click did not reopen the probe's tab");
        keys({"k"});
        CHECK_STEP(waitFor([](const Json& s) { return !s["calipers"]["measuring"].get<bool>() && s["calipers"]["ends"].get<int>() == 0; }, kStepTimeoutMs),
                   "calipers-off", "K did not turn the calipers off");
        // L: the trace; three clicks and a double-click outline an area.
        keys({"l"});
        CHECK_STEP(waitFor([](const Json& s) { return s["trace"]["tracing"].get<bool>(); }, kStepTimeoutMs), "trace-on", "L did not start the trace");
        const int w = image[2].get<int>();
        const std::vector<std::pair<int, int>> corners = {{cx - w / 8, top + height / 3}, {cx + w / 8, top + height / 3}, {cx + w / 8, top + height / 2}};
        for (const auto& [x, y] : corners) {
            xdo({"mousemove", "--sync", QString::number(x), QString::number(y)});
            xdo({"click", "1"});
        }
        xdo({"mousemove", "--sync", QString::number(cx - w / 8), QString::number(top + height / 2)});
        xdo({"click", "--repeat", "2", "--delay", "80", "1"});
        CHECK_STEP(waitFor([](const Json& s) { return s["trace"]["finished"].get<bool>() && s["trace"]["area_cm2"].is_number(); }, kStepTimeoutMs),
                   "trace-area", "clicks and a double-click on the live image did not outline an area");
        CHECK_STEP(m_state["trace"]["points"].get<int>() == 4 && m_state["trace"]["area_cm2"].get<double>() > 1, "trace-points",
                   "the trace did not keep the four clicked corners");
        screenshot("trace");
        keys({"l"});
        CHECK_STEP(waitFor([](const Json& s) { return !s["trace"]["tracing"].get<bool>() && s["trace"]["points"].get<int>() == 0; }, kStepTimeoutMs),
                   "trace-off", "L did not end the trace");
        // The mouse wheel over the live image zooms about the pointer; minus zooms back out.
        xdo({"mousemove", "--sync", QString::number(cx), QString::number(top + height / 2)});
        xdo({"click", "4"});
        CHECK_STEP(waitFor([](const Json& s) { return s["zoom"].get<double>() > 1; }, kStepTimeoutMs), "wheel-zoom", "the wheel did not zoom the live image");
        keys({"minus"});
        CHECK_STEP(waitFor([](const Json& s) { return s["zoom"].get<double>() == 1; }, kStepTimeoutMs), "zoom-out", "minus did not zoom back out");
    }

    void theAutopilotReachesTheGoalOrSaysWhyNot() {
        QVERIFY(waitFor([](const Json& s) { return !s["widgets"]["autopilot"].is_null(); }, kStepTimeoutMs));
        click(m_state["widgets"]["autopilot"]);
        const bool ended = waitFor(
            [](const Json& s) {
                const bool said = s["status"].get<std::string>().rfind("Autopilot: ", 0) == 0;
                return !s["autopilot"].get<bool>() && (s["reached"].get<bool>() || said);
            },
            kAutopilotTimeoutMs);
        CHECK_STEP(ended, "autopilot", "the autopilot neither reached the goal nor said why it stopped");
        CHECK_STEP(m_state["reached"].get<bool>() || !m_state["status"].get<std::string>().empty(), "autopilot", "the autopilot stopped silently");
        qInfo("autopilot: %s — %s", m_state["errors"].get<std::string>().c_str(), m_state["status"].get<std::string>().c_str());
        screenshot("autopilot-ended");  // the README's picture of the window at the goal
    }

    void escapeLeavesThePatientField() {
        QVERIFY(waitFor([](const Json& s) { return !s["widgets"]["patient"].is_null(); }, kStepTimeoutMs));
        const std::string patient = m_state["patient_text"];
        click(m_state["widgets"]["patient"]);
        CHECK_STEP(waitFor([](const Json& s) { return s["focus_in_text"].get<bool>(); }, kStepTimeoutMs), "patient-click", "clicking the Patient field did not focus it");
        type("ww");
        CHECK_STEP(waitFor([&](const Json& s) { return s["patient_text"] != patient; }, kStepTimeoutMs), "patient-type", "typing did not reach the Patient field");
        const double advance = probe(0);
        keys({"Escape"});
        CHECK_STEP(waitFor([&](const Json& s) { return !s["focus_in_text"].get<bool>() && s["patient_text"] == patient; }, kStepTimeoutMs), "patient-escape", "Escape did not leave the Patient field (or kept the typed text)");
        QCOMPARE(probe(0), advance);  // typing into the field moved no probe
        keys({"w"});
        CHECK_STEP(waitFor([&](const Json& s) { return s["probe"][0].get<double>() > advance + 1e-6; }, kStepTimeoutMs), "keys-after-escape", "W did not advance the probe after Escape");
    }

    // Last: each launch is a fresh trainer on a fresh screen.
    void theWindowLaysOutOnCommonScreens() {
        for (const QSize size : {QSize(1280, 720), QSize(1920, 1080)}) {
            launch(size);
            if (QTest::currentTestFailed()) return;
            checkLayout(QString("layout-%1x%2").arg(size.width()).arg(size.height()));
        }
    }
};

QTEST_GUILESS_MAIN(RealInputTest)
#include "test_real_input.moc"
