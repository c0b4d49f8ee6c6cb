#include "ui/ui_state.h"

#include "common/atomic_file.h"
#include "probe/kinematics.h"
#include "ui/anatomy_view.h"
#include "ui/mmode_strip.h"
#include "ui/sector_view.h"
#include "ui/trainer_window.h"
#include "usim/simulator.h"

#include <QAbstractItemView>
#include <QApplication>
#include <QComboBox>
#include <QLineEdit>
#include <QPushButton>
#include <QTabBar>
#include <QTabWidget>
#include <QStatusBar>

namespace teesim::ui {

namespace {
// A widget's rectangle on the screen, [x, y, width, height]; null when it is not shown.
Json screenRect(const QWidget* w) {
    if (!w || !w->isVisible()) return nullptr;
    const QPoint p = w->mapToGlobal(QPoint(0, 0));
    return Json::array({p.x(), p.y(), w->width(), w->height()});
}

// The shown part of a widget is all of it (no sibling, scroll or window edge hides a row).
bool whollyShown(const QWidget* w) {
    if (!w || !w->isVisible()) return false;
    const QRect inWindow(w->mapTo(w->window(), QPoint(0, 0)), w->size());
    return w->visibleRegion().boundingRect() == w->rect() && w->window()->rect().contains(inWindow);
}

// The open goal menu's entries by view ID, on the screen.
Json goalMenuEntries(const QComboBox* box) {
    Json out = Json::object();
    const QAbstractItemView* view = box ? box->view() : nullptr;
    if (!view || !view->isVisible()) return out;
    for (int row = 0; row < box->count(); ++row) {
        const QString id = box->itemData(row).toString();
        const QRect r = view->visualRect(view->model()->index(row, 0));
        if (id.isEmpty() || !r.isValid() || !view->viewport()->rect().intersects(r)) continue;
        const QPoint p = view->viewport()->mapToGlobal(r.topLeft());
        out[id.toStdString()] = Json::array({p.x(), p.y(), r.width(), r.height()});
    }
    return out;
}
} // namespace

Json uiStateOf(const TrainerWindow& w) {
    Json s;
    const auto a = w.state().toArray();
    s["probe"] = Json(std::vector<double>(a.begin(), a.end()));
    s["patient_ready"] = w.patientReady();
    s["frames"] = w.framesShown();
    s["policy"] = w.hasPolicy();
    s["anatomy_ready"] = w.anatomyView() && w.anatomyView()->anatomyReady();
    const QWidget* focus = QApplication::focusWidget();
    s["focus"] = focus ? focus->objectName().toStdString() : std::string();
    s["focus_in_text"] = qobject_cast<const QLineEdit*>(focus) != nullptr;
    const auto* goalBox = w.findChild<const QComboBox*>("goal");
    s["goal"] = goalBox ? goalBox->currentData().toString().toStdString() : std::string();
    s["goal_menu"] = goalMenuEntries(goalBox);
    const auto g = w.guidance();
    s["guidance"] = {{"arrows", w.hasGuidance()}, {"unsure", w.guidanceUnsure()}, {"hold_still", w.guidanceHoldStill()},
                     {"message", w.guidanceMessage().toStdString()}, {"action", std::vector<double>(g.begin(), g.end())},
                     {"busy", w.guidanceBusy()}};
    s["errors"] = w.errorText().toStdString();
    s["reached"] = w.showsCurrentState() && w.errorText().contains("goal reached");
    s["autopilot"] = w.autopilotRunning();
    s["heart"] = {{"beating", w.heartBeating()}, {"frozen", w.frozen()}, {"phase", w.cardiacPhase()}, {"ecg_phase", w.ecgMarkerPhase()},
                  {"still_reason", w.heartStillReason().toStdString()},
                  {"cine_frames", w.cineFrameCount()}, {"cine_index", w.cineIndex()}, {"cine_ms", w.cineSpanMs()},
                  {"cycle_ms", std::lround(1000 * w.heartCycleS())}};
    if (!w.lastClip().path.isEmpty())
        s["heart"]["clip"] = {{"path", w.lastClip().path.toStdString()}, {"frames", w.lastClip().frames}, {"frame_ms", w.lastClip().frameMs}};
    s["imaging"] = usim::knobs::record(w.imaging());
    s["imaging"]["header"] = w.imagingHeader().toStdString();
    if (const auto* live = w.findChild<const SectorView*>("live_view")) {
        const auto mm = live->caliperMm();
        const QRect r = live->imageRect();
        const QPoint at = live->mapToGlobal(r.topLeft());
        s["calipers"] = {{"measuring", live->measuring()}, {"ends", int(live->caliperEnds().size())}, {"mm", mm ? Json(*mm) : Json()},
                         {"image_rect", Json::array({at.x(), at.y(), r.width(), r.height()})}};
        const auto cm2 = live->traceAreaCm2();
        s["trace"] = {{"tracing", live->tool() == SectorView::Tool::Trace}, {"points", int(live->trace().size())},
                      {"finished", live->traceFinished()}, {"area_cm2", cm2 ? Json(*cm2) : Json()}};
        s["zoom"] = live->zoom();
    }
    if (const auto ef = w.efResult())
        s["ef"] = {{"edv_ml", ef->endDiastolicMl}, {"esv_ml", ef->endSystolicMl}, {"ef_percent", ef->ejectionFractionPercent}, {"biplane", ef->biplane}};
    if (const auto* mmode = w.findChild<const MmodeStrip*>("mmode"))
        s["mmode"] = {{"on", w.mmodeOn()}, {"columns", mmode->columnsWritten()}, {"cursor_deg", mmode->cursorDeg()}};
    s["status"] = w.statusBar()->currentMessage().toStdString();
    const auto* patient = w.findChild<const QLineEdit*>("patient");
    s["patient_text"] = patient ? patient->text().toStdString() : std::string();
    const QSize size = w.size();
    s["window"] = Json::array({w.mapToGlobal(QPoint(0, 0)).x(), w.mapToGlobal(QPoint(0, 0)).y(), size.width(), size.height()});
    Json rects = Json::object(), whole = Json::object();
    for (const char* name : {"live_view", "goal_view", "anatomy_view", "goal", "goal_source", "guide_mode", "autopilot", "patient", "guidance"}) {
        const auto* widget = w.findChild<const QWidget*>(name);
        rects[name] = screenRect(widget);
        whole[name] = whollyShown(widget);
    }
    s["widgets"] = rects;
    s["wholly_shown"] = whole;
    // The side panel's tabs by their text, screen rectangles of their tab buttons.
    Json tabs = Json::object();
    if (const auto* side = w.findChild<const QTabWidget*>("side_tabs")) {
        for (int i = 0; i < side->count(); ++i) {
            const QRect r = side->tabBar()->tabRect(i);
            const QPoint at = side->tabBar()->mapToGlobal(r.topLeft());
            tabs[side->tabText(i).replace(QStringLiteral("&&"), QStringLiteral("&")).toStdString()] = Json::array({at.x(), at.y(), r.width(), r.height()});
        }
        s["tab"] = side->tabText(side->currentIndex()).replace(QStringLiteral("&&"), QStringLiteral("&")).toStdString();
    }
    s["tabs"] = tabs;
    return s;
}

UiStateWriter::UiStateWriter(const TrainerWindow& window, QString path, QObject* parent)
    : QObject(parent), m_window(window), m_path(std::move(path)) {
    connect(&m_timer, &QTimer::timeout, this, &UiStateWriter::poll);
    m_timer.start(kUiStatePollMs);
}

void UiStateWriter::poll() {
    std::string text = uiStateOf(m_window).dump(1) + "\n";
    if (text == m_last) return;
    writeFileAtomic(m_path.toStdString(), text);
    m_last = std::move(text);
}

} // namespace teesim::ui
