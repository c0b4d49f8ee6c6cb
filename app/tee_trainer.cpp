// tee-trainer: the desktop TEE navigation trainer.

#include "anatomy/cohort.h"
#include "common/error.h"
#include "common/resources.h"
#include "rl/model_info.h"
#include "ui/anatomy_view.h"
#include "ui/trainer_window.h"
#include "ui/ui_state.h"
#include "probe/probe_state.h"

#include <QApplication>
#include <QCommandLineParser>
#include <QElapsedTimer>
#include <QEventLoop>
#include <QIcon>
#include <QMessageBox>
#include <QScreen>
#include <QTimer>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <functional>
#include <optional>
#include <set>
#include <vector>

namespace {

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
}

// Waits in the event loop until `done` holds (or the timeout passes); false on timeout.
template <class F>
bool waitFor(F done, int timeoutMs) {
    QElapsedTimer clock;
    clock.start();
    QTimer wake;  // sleeps between events instead of spinning a core the workers need
    wake.start(20);
    while (!done()) {
        if (clock.elapsed() > timeoutMs) return false;
        QApplication::processEvents(QEventLoop::AllEvents | QEventLoop::WaitForMoreEvents);
    }
    return true;
}

// --bench, last: the beating heart's loop on screen with the policy's guidance running towards
// ME 2CH (loaded by `loadPolicy`): the frames shown per second over 5 s, and the phases they showed.
void benchCine(teesim::ui::TrainerWindow& window, const std::function<void()>& loadPolicy) {
    constexpr double kCineSeconds = 5.0;
    loadPolicy();
    window.selectGoal("me_2ch");
    if (!waitFor([&] { return window.heartBeating(); }, 60000)) {
        std::printf("| beating heart | did not build | |\n");
        return;
    }
    waitFor([] { return false; }, 500);
    const int frames = window.framesShown();
    std::set<double> phases;
    QElapsedTimer clock;
    clock.start();
    waitFor([&] { return phases.insert(window.cardiacPhase()), clock.elapsed() >= kCineSeconds * 1000; }, 60000);
    const double fps = (window.framesShown() - frames) / (clock.elapsed() / 1000.0);
    std::printf("| beating heart: live %dx%d frames shown per second, guidance %s, over %.0f s (%zu phases shown) | %.1f /s | 1 |\n",
                window.liveImage().width(), window.liveImage().height(), window.hasPolicy() ? "running" : "off (no model)",
                kCineSeconds, phases.size(), fps);
}

// --bench: the window's responsiveness figures (median ms), printed as a Markdown table.
int runBench(teesim::ui::TrainerWindow& window, const teesim::env::PatientBank& bank, const std::string& id, int n,
             const QString& screenshot, const std::function<void()>& loadPolicy) {
    using namespace teesim;
    if (!waitFor([&] { return window.patientReady() && window.framesShown() > 0; }, 120000)) {
        std::cerr << "tee-trainer --bench: the patient did not load\n";
        return 1;
    }
    ui::AnatomyView* view = window.anatomyView();
    waitFor([&] { return !view->available() || view->anatomyReady(); }, 60000);
    waitFor([] { return false; }, 300);  // let the first renders settle
    std::printf("| figure | median | runs |\n|---|---|---|\n");
    if (view->available()) {
        std::vector<double> ms;
        view->renderNow();  // warm-up (shader compilation)
        for (int i = 0; i < n; ++i) {
            view->orbitCamera(360.0 / n, 0.0);
            view->renderNow();
            ms.push_back(view->lastRenderMs());
        }
        std::printf("| 3D view render at %dx%d (%d display triangles + probes, sectors) | %.1f ms | %d |\n", view->width(),
                    view->height(), view->displayTriangles(), median(ms), n);
    } else {
        std::printf("| 3D view | no X display | |\n");
    }
    // A probe move redrawing the live image: the simulator's 256x256 render plus the
    // conversion to a QImage, on this (one) thread.
    const env::PatientContextPtr ctx = bank.get(id);
    const probe::ProbeState start = ctx->viewStates.at("me_4ch");
    const probe::ActionScale step;
    std::vector<double> frameMs;
    for (int i = 0; i < n; ++i) {
        probe::DofVector a{};
        a[size_t(i % 5)] = (i / 5) % 2 ? -1.0 : 1.0;
        const probe::ProbeState s = probe::applyAction(start, a, step, ctx->limits);
        QElapsedTimer clock;
        clock.start();
        const ui::RenderedFrame f = ui::TrainerWindow::renderFrame(*ctx, s, false);
        frameMs.push_back(double(clock.nsecsElapsed()) / 1e6);
        if (f.image.isNull()) return 1;
    }
    std::printf("| probe move -> new %dx%d live image (simulation + conversion, one core) | %.1f ms | %d |\n",
                ui::TrainerWindow::kMinImageSize, ui::TrainerWindow::kMinImageSize, median(frameMs), n);
    // The same through the window: a key-press-sized move until the new frame is shown
    // (worker thread, hand-over, painting), and the 3D view's redraw for it.
    std::vector<double> liveMs, bothMs;
    probe::ProbeState s = start;
    for (int i = 0; i < n; ++i) {
        probe::DofVector a{};
        a[size_t(i % 5)] = (i / 5) % 2 ? -1.0 : 1.0;
        s = probe::applyAction(s, a, step, ctx->limits);
        const int frames = window.framesShown();
        const int renders = view->renderCount();
        QElapsedTimer clock;
        clock.start();
        window.setState(s);
        double live = -1;
        waitFor(
            [&] {
                if (live < 0 && window.framesShown() > frames) live = double(clock.nsecsElapsed()) / 1e6;
                return live >= 0 && (!view->available() || view->renderCount() > renders);
            },
            10000);
        liveMs.push_back(live);
        bothMs.push_back(double(clock.nsecsElapsed()) / 1e6);
        waitFor([] { return false; }, 20);  // idle between moves, as between key presses
    }
    std::printf("| probe move in the window -> new live image shown (worker thread, hand-over) | %.1f ms | %d |\n",
                median(liveMs), n);
    if (view->available())
        std::printf("| probe move in the window -> 3D view redrawn too | %.1f ms | %d |\n", median(bothMs), n);
    benchCine(window, loadPolicy);
    if (!screenshot.isEmpty()) window.grab().save(screenshot);
    return 0;
}

// The command line's options.
void addOptions(QCommandLineParser& parser) {
    parser.setApplicationDescription("TEE navigation trainer: steer a simulated TEE probe to the standard views.");
    parser.addHelpOption();
    parser.addOption({"cohort", "Cohort: default or laa.", "name", "default"});
    parser.addOption({"patient", "Patient ID (default: the cohort's first test patient).", "id"});
    parser.addOption({"nifti", "A patient of your own: this trainer's label map, TotalSegmentator's mask folders (comma-separated: the total and heartchambers_highres outputs) or a multilabel map with --labels.", "paths"});
    parser.addOption({"labels", "Class map of a multilabel --nifti file: total, heartchambers_highres or a JSON file.", "map"});
    parser.addOption({"ct", "With --nifti: the CT the labels were segmented from (.nii/.nii.gz, or its DICOM series folder).", "path"});
    parser.addOption({"model", "Guidance policy (a model file from tee-cli train; default: the shipped models/crl-ba.teemodel; crl-ba-laa.teemodel on the laa cohort).", "path"});
    parser.addOption({"no-model", "Start without a guidance policy (manual training)."});
    parser.addOption({"bench", "Measure the window's responsiveness (N runs each), print the figures and exit.", "N"});
    parser.addOption({"screenshot", "With --bench: save a picture of the window here.", "png"});
    parser.addOption({"ui-state", "Keep the window's state (probe, keyboard focus, guidance, status bar, where the controls are on the screen) in this JSON file, rewritten as it changes: for scripts and tests that drive the trainer with real input events.", "path"});
}

// The model file at `path`, read once: for its simulator here and its weights in the window.
// None for no path, a missing file or an unreadable one (reported when the window loads it).
std::optional<teesim::rl::ModelFile> readModelFile(const std::string& path) {
    std::optional<teesim::rl::ModelFile> model;
    if (!path.empty() && std::filesystem::exists(path)) {
        try {
            model = teesim::rl::ModelFile::read(path);
        } catch (const teesim::Error&) {
            // An unreadable model is reported when the window loads it.
        }
    }
    return model;
}

// Inside the screen (a window manager would keep it there; without one it would be cut).
void fitToScreen(QWidget& window) {
    if (const QScreen* screen = QGuiApplication::primaryScreen()) {
        const QRect avail = screen->availableGeometry();
        window.resize(std::min(window.width(), avail.width()), std::min(window.height(), avail.height()));
    }
}

// --nifti (with --labels and --ct): a patient of one's own. False, saying why, for --labels
// or --ct without --nifti.
bool openOwnPatient(const QCommandLineParser& parser, teesim::ui::TrainerWindow& window) {
    if (parser.isSet("nifti")) {
        teesim::anatomy::ImportOptions o;
        for (const QString& p : parser.value("nifti").split(',', Qt::SkipEmptyParts)) o.paths.push_back(p.toStdString());
        o.labels = parser.value("labels").toStdString();
        o.ctPath = parser.value("ct").toStdString();
        window.openSegmentation(o);
    } else if (parser.isSet("labels") || parser.isSet("ct")) {
        std::cerr << "tee-trainer: --labels and --ct go with --nifti\n";
        return false;
    }
    return true;
}

// The guidance policy: --model's (a dialog says when it cannot be used), none with
// --no-model, else the shipped one. `model`: the file already read, if it was.
void loadGuidancePolicy(const QCommandLineParser& parser, teesim::ui::TrainerWindow& window,
                        const std::optional<teesim::rl::ModelFile>& model) {
    if (parser.isSet("model")) {
        QString why;
        if (!(model ? window.usePolicy(*model, &why) : window.loadPolicy(parser.value("model"), &why)))
            QMessageBox::warning(&window, "Guidance model", "Cannot use the guidance model:\n" + why +
                                                                 "\n\nThe trainer works without guidance (manual training).");
    } else if (!parser.isSet("no-model")) {
        window.loadShippedPolicy(model ? &*model : nullptr);
    }
}

} // namespace

int main(int argc, char** argv) {
    QApplication app(argc, argv);
    QApplication::setApplicationName("tee-trainer");
    QApplication::setDesktopFileName("org.teesim.TeeTrainer");
    QApplication::setWindowIcon(QIcon::fromTheme("tee-trainer"));  // found once the package is installed
    QCommandLineParser parser;
    addOptions(parser);
    parser.process(app);
    try {
        auto cohort = teesim::anatomy::Cohort::byName(parser.value("cohort").toStdString());
        const std::string id = parser.isSet("patient") ? parser.value("patient").toStdString() : cohort->defaultPatientId();
        cohort->entry(id);
        // The simulator renders what the guidance model was trained on (its recorded config;
        // the models of earlier releases: the fixed 128-line polar grid).
        teesim::usim::SimulatorConfig sim;
        const std::string modelPath = parser.isSet("model") ? parser.value("model").toStdString()
                                      : parser.isSet("no-model") ? std::string()
                                                                 : teesim::shippedModelPath(cohort->config().name);
        std::optional<teesim::rl::ModelFile> model = readModelFile(modelPath);
        if (model) sim = model->info.simulator;
        auto bank = std::make_shared<const teesim::env::PatientBank>(cohort, sim);
        teesim::ui::TrainerWindow window(bank, id);
        fitToScreen(window);
        std::unique_ptr<teesim::ui::UiStateWriter> uiState;
        if (parser.isSet("ui-state")) uiState = std::make_unique<teesim::ui::UiStateWriter>(window, parser.value("ui-state"));
        window.show();
        if (!openOwnPatient(parser, window)) return 2;
        if (parser.isSet("bench")) {
            bool ok = false;
            const int n = parser.value("bench").toInt(&ok);
            if (!ok || n < 1) {
                std::cerr << "tee-trainer: --bench needs a positive number of runs\n";
                return 2;
            }
            return runBench(window, *bank, id, n, parser.value("screenshot"), [&] { loadGuidancePolicy(parser, window, model); });
        }
        loadGuidancePolicy(parser, window, model);
        model.reset();  // its weights are the window's now
        return app.exec();
    } catch (const teesim::Error& e) {
        std::cerr << "tee-trainer: " << e.what() << "\n";
        return 1;
    }
}
