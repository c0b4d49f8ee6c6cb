#pragma once
// Named anatomical landmarks of a patient (world frame, mm; directions are unit vectors).

#include "common/geometry.h"
#include "common/json_util.h"

#include <string>
#include <vector>

namespace teesim::anatomy {

struct LabelVolume;

struct Landmarks {
    Vec3 lvApex{0, 0, 0};             // endocardial LV apex
    Vec3 mitralCentre{0, 0, 0};       // mitral annulus centre
    Vec3 mitralNormal{0, 0, 1};       // annulus plane normal, LA -> LV
    Vec3 tricuspidCentre{0, 0, 0};    // tricuspid annulus centre
    Vec3 aorticValveCentre{0, 0, 0};  // aortic annulus centre
    Vec3 aorticRootAxis{0, 0, 1};     // root axis, LV -> ascending aorta
    Vec3 lvot{0, 0, 0};               // LV outflow tract centre, ~1 cm below the aortic valve
    Vec3 laaOrifice{0, 0, 0};         // LAA ostium centre
    Vec3 laaTip{0, 0, 0};             // LAA tip
    Vec3 laCentre{0, 0, 0};           // LA cavity centroid
    Vec3 rvCentre{0, 0, 0};           // RV cavity centroid

    // A landmark by its JSON name ("lv_apex", "mitral_centre", ...); throws teesim::Error if unknown.
    Vec3 byName(const std::string& name) const;
    static const std::vector<std::string>& names();

    Json toJson() const;
    // Throws teesim::Error naming `context` and the field on a missing or malformed entry.
    static Landmarks fromJson(const Json& j, const std::string& context);
};

// Landmarks derived from a label map (for label maps imported without landmarks).
// Needs the LA, LV, RA, RV and aorta; uses the valve and LAA labels where present.
Landmarks deriveLandmarks(const LabelVolume& volume);

} // namespace teesim::anatomy
