// The trainer's beating heart: the patient's keyframes built in the background, the loop's
// clock, the ECG strip, freeze and cine review (docs/ARCHITECTURE.md §4).
#include "ui/trainer_window.h"

#include "common/error.h"
#include "progress/progress_db.h"
#include "ui/ecg_strip.h"
#include "ui/image_convert.h"
#include "ui/mmode_strip.h"
#include "ui/sector_view.h"
#include "ui/trainer_window_internal.h"
#include "usim/beating_heart.h"
#include "usim/image_io.h"

#include <QCheckBox>
#include <QDateTime>
#include <QDir>
#include <QFileInfo>
#include <QFormLayout>
#include <QPushButton>
#include <QRegularExpression>
#include <QStatusBar>
#include <QVBoxLayout>
#include <QtConcurrent/QtConcurrent>

#include <cmath>

namespace teesim::ui {

using namespace trainer_detail;

namespace {
constexpr int kCineFrameMs = 30;       // the loop's clock: up to 33 frames per second
constexpr qint64 kCineKeepMs = 3000;   // frames kept for review when frozen, as a machine keeps its last seconds

double wrapped(double phase) { return phase - std::floor(phase); }

const QString kStillHeartText = QStringLiteral("ECG: the heart is still (\"Beating heart\" is off)");

// A cohort patient's own heart; an imported one's the defaults.
anatomy::CardiacParameters heartOf(const env::PatientBank& bank, const std::string& id) {
    try {
        return bank.cohort().cardiacParameters(id);
    } catch (const std::exception&) {
        return {};
    }
}
} // namespace

QWidget* TrainerWindow::buildLiveColumn(QWidget* parent) {
    auto* column = new QWidget(parent);
    auto* layout = new QVBoxLayout(column);
    layout->setContentsMargins(0, 0, 0, 0);
    layout->setSpacing(2);
    m_live->setParent(column);
    layout->addWidget(m_live, 1);
    m_mmode = new MmodeStrip(column);
    m_mmode->setObjectName("mmode");
    m_mmode->hide();  // the M-mode key / box shows it
    layout->addWidget(m_mmode);
    m_ecg = new EcgStrip(column);
    layout->addWidget(m_ecg);
    m_ecg->setCycle(std::nullopt, QStringLiteral("ECG: the heart is still until the patient's beating heart is built"));
    m_cineTimer.setInterval(kCineFrameMs);
    connect(&m_cineTimer, &QTimer::timeout, this, &TrainerWindow::cineTick);
    connect(&m_heartWatcher, &QFutureWatcher<HeartBuild>::finished, this, &TrainerWindow::onHeartBuilt);
    return column;
}

bool TrainerWindow::heartBeating() const { return m_heart && m_heartBeats; }

double TrainerWindow::cardiacPhase() const { return m_shownPhase; }

double TrainerWindow::heartCycleS() const { return m_heart ? m_heart->cycle().cycleS() : 0.0; }

double TrainerWindow::ecgMarkerPhase() const { return m_ecg->phase(); }
QString TrainerWindow::heartStillReason() const { return m_ecg->stillReason(); }

void TrainerWindow::startHeart() {
    m_cineTimer.stop();
    m_heart.reset();
    m_goalLoop = {};  // the goal image shows the new patient's end-diastole
    refreshImagingSimulators();  // the new patient's with the knobs
    m_cine.clear();
    m_cineIndex = -1;
    m_frozen = false;
    m_phase = m_shownPhase = 0;
    m_ecg->setPhase(0);
    const env::PatientContextPtr ctx = m_c.patient();
    if (!ctx || !m_heartBeats) {
        m_ecg->setCycle(std::nullopt, kStillHeartText);
        return;
    }
    if (m_heartWatcher.isRunning()) {  // another patient's: this one follows it
        m_heartPending = true;
        return;
    }
    m_heartPending = false;
    m_ecg->setCycle(std::nullopt, QStringLiteral("ECG: building the beating heart…"));
    const anatomy::CardiacParameters cardiac = heartOf(*m_bank, ctx->patient->id());
    m_heartWatcher.setFuture(QtConcurrent::run(&m_loadPool, [ctx, cardiac]() -> HeartBuild {
        HeartBuild b;
        b.ctx = ctx;
        try {
            // The static simulator is the heart's end-diastole; it lives as long as the context.
            b.heart = std::make_shared<const usim::BeatingHeart>(ctx->simulator, cardiac);
        } catch (const std::exception& e) {
            b.error = e.what();
        }
        return b;
    }));
}

void TrainerWindow::onHeartBuilt() {
    const HeartBuild b = m_heartWatcher.result();
    if (m_heartPending || b.ctx != m_c.patient()) return startHeart();  // built for a patient no longer shown
    if (!b.heart) {
        m_ecg->setCycle(std::nullopt, QStringLiteral("This patient's heart cannot beat: %1 The image stays still.").arg(QString::fromStdString(b.error)));
        statusBar()->showMessage(QStringLiteral("This patient's heart cannot beat (%1): the image stays still.").arg(QString::fromStdString(b.error)), 15000);
        return;
    }
    m_heart = b.heart;
    refreshImagingSimulators();
    if (m_heartBeats) playLoop();
    refreshGoalLoop();
}

void TrainerWindow::playLoop() {
    m_ecg->setCycle(m_heart->cycle());
    m_phaseAtClock = m_phase;
    m_cineClock.start();
    m_cineTimer.start();
}

void TrainerWindow::setHeartBeats(bool on) {
    if (m_heartBox && m_heartBox->isChecked() != on) {
        const QSignalBlocker block(m_heartBox);
        m_heartBox->setChecked(on);
    }
    if (on == m_heartBeats) return;
    m_heartBeats = on;
    if (!on) {
        m_cineTimer.stop();
        m_frozen = false;
        m_cine.clear();
        m_cineIndex = -1;
        m_phase = 0;
        m_ecg->setCycle(std::nullopt, kStillHeartText);
        refreshGoalLoop();
        if (m_c.patient()) requestRender();  // end-diastole
        return;
    }
    if (!m_heart) return startHeart();
    playLoop();
    refreshGoalLoop();
}

void TrainerWindow::cineTick() {
    if (!heartBeating() || m_frozen || replaying()) return;
    m_phase = wrapped(m_phaseAtClock + m_cineClock.elapsed() / 1000.0 / m_heart->cycle().cycleS());
    requestRender();
}

void TrainerWindow::keepCineFrame(const RenderedFrame& f) {
    m_shownPhase = f.phase;
    m_ecg->setPhase(f.phase);
    showGoalLoopFrame(f.phase);
    if (!heartBeating() || m_frozen) return;
    const qint64 now = m_cineClock.elapsed();
    m_cine.push_back({f, now});
    while (!m_cine.empty() && now - m_cine.front().shownMs > kCineKeepMs) m_cine.pop_front();
}

void TrainerWindow::setFrozen(bool frozen) {
    if (frozen == m_frozen) return;
    if (frozen && !heartBeating()) return;  // a still heart has nothing to freeze
    m_frozen = frozen;
    if (frozen) {
        m_phase = m_shownPhase;  // renders from now on (a resize) show the frozen frame's phase
        m_cineIndex = int(m_cine.size()) - 1;
        statusBar()->showMessage(QStringLiteral("Frozen: ←/→ step through the last %1 frames; Space returns to live.").arg(m_cine.size()), 5000);
        return;
    }
    m_cineIndex = -1;
    m_phaseAtClock = m_phase;
    m_cineClock.start();
    m_cine.clear();  // the kept frames were of the probe's last position; the clock starts again
    requestRender();
}

void TrainerWindow::stepCine(int frames) {
    if (!m_frozen || m_cine.empty()) return;
    m_cineIndex = std::clamp(m_cineIndex + frames, 0, int(m_cine.size()) - 1);
    const RenderedFrame& f = m_cine[size_t(m_cineIndex)].frame;
    m_live->setImage(f.image, f.mmPerPixel, f.depthMm, f.state.omniplaneDeg, f.apexYPx);
    m_phase = m_shownPhase = f.phase;  // a re-render while frozen (a resize) shows this phase
    m_ecg->setPhase(f.phase);
    showGoalLoopFrame(f.phase);
}

bool TrainerWindow::cineKey(int key) {
    if (key == Qt::Key_Space) {
        setFrozen(!m_frozen);
        return true;
    }
    if (key == Qt::Key_P) {
        storeLoop();
        return true;
    }
    if (!m_frozen) return false;
    if (key == Qt::Key_Left) stepCine(-1);
    else if (key == Qt::Key_Right) stepCine(1);
    else return false;
    return true;
}

void TrainerWindow::setGoalLoops(bool on) {
    if (m_goalLoopBox->isChecked() != on) m_goalLoopBox->setChecked(on);  // its handler refreshes
}

bool TrainerWindow::goalLoops() const { return m_goalLoopBox->isChecked(); }

// The loop is the goal pose at each keyframe of the shown patient's heart, rendered in the
// background once per goal; a Template goal (another patient's image), an image-only goal, a still
// heart or the box off leave the goal image frozen at end-diastole.
void TrainerWindow::refreshGoalLoop() {
    const bool hadLoop = !m_goalLoop.frames.empty();
    m_goalLoop = {};
    const env::PatientContextPtr ctx = m_c.patient();
    const auto& pose = m_c.goalPose();
    const bool own = ctx && pose && !goalIsImageOnly() && m_c.goalImageContext(m_c.goalId()) == ctx;
    if (!goalLoops() || !heartBeating() || !own) {
        if (hadLoop && m_goalWatcher.isFinished() && !goalIsImageOnly() && pose) {
            const RenderedFrame f = m_goalWatcher.result();  // back to the end-diastolic goal image
            m_goal->setImage(f.image, f.mmPerPixel, f.depthMm, f.state.omniplaneDeg, f.apexYPx);
        }
        return;
    }
    if (m_goalLoopWatcher.isRunning()) {  // another goal's loop: this one follows it
        m_goalLoopPending = true;
        return;
    }
    m_goalLoopPending = false;
    GoalLoop job{ctx, *pose, m_heart, {}};
    const int side = m_goal->renderSide(kMinImageSize, kMaxImageSize);
    m_goalLoopWatcher.setFuture(QtConcurrent::run(&m_loadPool, [job, side]() mutable {
        for (int k = 0; k < job.heart->keyframes(); ++k)
            job.frames.push_back(renderFrame(*job.ctx, job.state, false, side, job.heart.get(), job.heart->keyframePhase(k)));
        return job;
    }));
}

void TrainerWindow::onGoalLoopRendered() {
    GoalLoop loop = m_goalLoopWatcher.result();
    const auto& pose = m_c.goalPose();
    const bool current = !m_goalLoopPending && loop.ctx == m_c.patient() && loop.heart == m_heart && pose && *pose == loop.state &&
                         goalLoops() && heartBeating() && !goalIsImageOnly();
    if (!current) return refreshGoalLoop();  // rendered for a goal or a heart no longer shown
    m_goalLoop = std::move(loop);
    showGoalLoopFrame(m_shownPhase);
}

void TrainerWindow::showGoalLoopFrame(double phase) {
    if (m_goalLoop.frames.empty() || !m_heart) return;
    const RenderedFrame& f = m_goalLoop.frames[size_t(m_heart->keyframeAt(phase))];
    m_goal->setImage(f.image, f.mmPerPixel, f.depthMm, f.state.omniplaneDeg, f.apexYPx);
}

// A button beside the measurements stores the loop (key P), as a machine stores a clip.
void TrainerWindow::buildClipControls(QFormLayout* form, QWidget* page) {
    auto* store = new QPushButton(QStringLiteral("Store the last heart cycle (P)"), page);
    store->setObjectName("store_loop");
    store->setFocusPolicy(Qt::NoFocus);
    store->setToolTip(QStringLiteral("An animated PNG of the last cardiac cycle on the live image (frozen: the cycle up to the "
                                     "frame shown), in the trainer's clips folder"));
    connect(store, &QPushButton::clicked, this, [this] { storeLoop(); });
    form->addRow(QStringLiteral("Clip"), store);
}

QString TrainerWindow::clipsDir() { return progress::userDataDir() + QStringLiteral("/clips"); }

// The kept frames of one heart cycle ending at the frame on screen (live: the newest), all of
// its size and pixel format (the teaching overlay colours a frame), oldest first; a machine stores
// its clips by the ECG the same way.
std::vector<const TrainerWindow::CineFrame*> TrainerWindow::lastCycleFrames() const {
    std::vector<const CineFrame*> out;
    if (!m_heart || m_cine.empty()) return out;
    const int end = m_frozen && m_cineIndex >= 0 ? m_cineIndex : int(m_cine.size()) - 1;
    const CineFrame& last = m_cine[size_t(end)];
    const qint64 cycleMs = qint64(std::lround(m_heart->cycle().cycleS() * 1000.0));
    for (int i = end; i >= 0; --i) {
        const CineFrame& f = m_cine[size_t(i)];
        if (last.shownMs - f.shownMs >= cycleMs || f.frame.image.size() != last.frame.image.size() ||
            f.frame.image.format() != last.frame.image.format())
            break;
        out.insert(out.begin(), &f);
    }
    return out;
}

QString TrainerWindow::storeLoop() {
    const std::vector<const CineFrame*> cycle = lastCycleFrames();
    if (!heartBeating() || cycle.size() < 2) {
        statusBar()->showMessage(QStringLiteral("Nothing to store: the loop keeps frames while the heart beats"), kMessageMs);
        return {};
    }
    std::vector<cv::Mat> frames;
    for (const CineFrame* f : cycle) frames.push_back(toMat(f->frame.image));
    const qint64 spanMs = cycle.back()->shownMs - cycle.front()->shownMs;
    const int frameMs = std::max(1, int(std::lround(double(spanMs) / double(frames.size() - 1))));
    // The patient's ID as a file name (an imported patient's may hold any character), stamped to
    // the millisecond; a second clip in the same millisecond gets a count.
    QString name = QString::fromStdString(m_c.patient()->patient->id());
    name.replace(QRegularExpression(QStringLiteral("[^A-Za-z0-9._-]")), QStringLiteral("_"));
    const QString stem = clipsDir() + "/" + name + "-" + QDateTime::currentDateTime().toString(QStringLiteral("yyyyMMdd-HHmmss-zzz"));
    QString path = stem + ".png";
    for (int n = 2; QFileInfo::exists(path); ++n) path = stem + "-" + QString::number(n) + ".png";
    try {
        if (!QDir().mkpath(clipsDir())) throw Error(clipsDir().toStdString() + ": cannot create the clips folder");
        usim::writeAnimatedPngAtomic(path.toStdString(), frames, frameMs);
    } catch (const std::exception& e) {
        statusBar()->showMessage(QStringLiteral("The clip was not stored: %1").arg(QString::fromUtf8(e.what())), kMessageMs);
        return {};
    }
    m_lastClip = {path, int(frames.size()), frameMs};
    statusBar()->showMessage(QStringLiteral("Stored the last heart cycle (%1 frames, %2 ms each) in %3").arg(frames.size()).arg(frameMs).arg(path),
                             kMessageMs);
    return path;
}

} // namespace teesim::ui
