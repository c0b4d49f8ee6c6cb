#include "ui/x_display.h"

#include <cstdlib>

#include <X11/Xlib.h>

namespace teesim::ui {

bool xDisplayAvailable(std::string* why) {
    const char* name = std::getenv("DISPLAY");
    if (!name || !*name) {
        if (why) *why = "DISPLAY is not set";
        return false;
    }
    Display* display = XOpenDisplay(name);
    if (!display) {
        if (why) *why = std::string("cannot open the X display ") + name;
        return false;
    }
    XCloseDisplay(display);
    return true;
}

} // namespace teesim::ui
