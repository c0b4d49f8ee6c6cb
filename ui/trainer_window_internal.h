#pragma once
// Private to the trainer window's source files: what more than one of them uses
// (trainer_window.cpp, trainer_layout.cpp, trainer_guidance_panel.cpp).

#include "views/view_catalogue.h"

#include <QAbstractButton>
#include <QSignalBlocker>
#include <QString>

namespace teesim::ui::trainer_detail {

inline constexpr double kSliderScale = 10.0;  // slider units per mm or degree

inline constexpr const char* kProbeKeys = "Keys: W/S advance/withdraw · A/D rotate counter-clockwise/clockwise · Q/E omniplane −/+ · "
                                          "R/F anteflex/retroflex · Z/C lateral flex left/right · Space freeze/live (frozen: ←/→ step)";
// The machine's knobs' keys (the Imaging tab shows them; F1 lists them with the probe's).
inline constexpr const char* kImagingKeys = "Keys: PgUp/PgDn depth · ↑/↓ gain · ,/. sector width · [/] dynamic range · T frequency · +/− zoom · K calipers · L trace · M M-mode · P store the loop";
inline constexpr int kMessageMs = 30000;  // how long the status bar shows a measurement or a stored clip

// Reflects a state set from code in its check box / button without re-entering its handler.
inline void setCheckedQuietly(QAbstractButton* b, bool on) {
    if (b->isChecked() == on) return;
    const QSignalBlocker block(b);
    b->setChecked(on);
}

// A view's entry in the goal picker (indented under its group's heading).
inline QString goalItemText(const views::ViewDefinition& v) { return QString::fromStdString("   " + v.name + " — " + v.title); }

} // namespace teesim::ui::trainer_detail
