#pragma once
// The trainer window's state as JSON, for scripts and tests that drive the real binary with
// real input events (tee-trainer --ui-state PATH): the probe, where the keyboard focus is, what
// the guidance panel shows, the status bar, and where the controls are on the screen (and the
// goal menu's entries while it is open), so a test can click them through the X server.

#include "common/json_util.h"

#include <QObject>
#include <QString>
#include <QTimer>

namespace teesim::ui {

class TrainerWindow;

Json uiStateOf(const TrainerWindow& window);

// Rewrites `path` (atomically) whenever the state changed, checked every kUiStatePollMs.
class UiStateWriter : public QObject {
    Q_OBJECT
public:
    static constexpr int kUiStatePollMs = 50;
    UiStateWriter(const TrainerWindow& window, QString path, QObject* parent = nullptr);

private:
    void poll();
    const TrainerWindow& m_window;
    QString m_path;
    std::string m_last;
    QTimer m_timer;
};

} // namespace teesim::ui
