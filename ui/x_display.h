#pragma once
// Whether an X display can be opened (VTK's render window needs one, even offscreen, and
// aborts the process when it cannot open it). Kept apart: Xlib's macros clash with Qt and VTK.

#include <string>

namespace teesim::ui {

// True when $DISPLAY names a display that opens; otherwise false with the reason.
bool xDisplayAvailable(std::string* why = nullptr);

} // namespace teesim::ui
