#pragma once
// Named anatomical landmarks of a patient (world frame, mm; directions are unit vectors).

#include "common/geometry.h"
#include "common/json_util.h"

#include <limits>
#include <string>
#include <vector>

namespace teesim::anatomy {

struct LabelVolume;

inline constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// The basal level of the LV (the TG basal short axis): at the open mitral leaflets' tips, so that
// a plane there still cuts the LV and the closed leaflets at end-systole, when the annulus has
// descended by the MAPSE (12-16 mm).
constexpr double kLvBaseBelowAnnulusMm = 16.5;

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
    // Landmarks of the comprehensive views (anatomy version 2). Label maps or landmark files
    // that cannot provide one leave it NaN: the views that need it are then unavailable.
    Vec3 lvCentre{kNan, kNan, kNan};          // LV cavity centre on the long axis (mid-papillary level)
    Vec3 lvBase{kNan, kNan, kNan};            // LV long axis kLvBaseBelowAnnulusMm below the mitral annulus (basal level)
    Vec3 raCentre{kNan, kNan, kNan};          // RA cavity centroid
    Vec3 rvot{kNan, kNan, kNan};              // RV outflow tract centre below the pulmonic valve
    Vec3 pulmonicValveCentre{kNan, kNan, kNan};
    Vec3 svcJunction{kNan, kNan, kNan};       // superior vena cava entering the RA
    Vec3 ivcJunction{kNan, kNan, kNan};       // inferior vena cava entering the RA
    Vec3 ascendingAorta{kNan, kNan, kNan};    // ascending aorta centre about 35 mm above the aortic valve
    Vec3 ascendingAortaAxis{kNan, kNan, kNan};
    Vec3 descendingAorta{kNan, kNan, kNan};   // descending aorta centre at the LA's level
    Vec3 descendingAortaAxis{kNan, kNan, kNan};
    Vec3 archApex{kNan, kNan, kNan};          // highest point of the aortic arch's centreline
    Vec3 archAxis{kNan, kNan, kNan};          // arch direction at its apex (proximal -> distal)

    // A landmark by its JSON name ("lv_apex", "mitral_centre", ...); throws teesim::Error if unknown.
    Vec3 byName(const std::string& name) const;
    static const std::vector<std::string>& names();
    // Whether the landmark is known (finite) for this patient.
    bool has(const std::string& name) const;
    // Directions (unit vectors) rather than points.
    static bool isDirection(const std::string& name);

    Json toJson() const;
    // Throws teesim::Error naming `context` and the field on a missing or malformed entry.
    static Landmarks fromJson(const Json& j, const std::string& context);
};

// Landmarks derived from a label map (for label maps imported without landmarks).
// Needs the LA, LV, RA, RV and aorta; uses the valve and LAA labels where present.
Landmarks deriveLandmarks(const LabelVolume& volume);

} // namespace teesim::anatomy
