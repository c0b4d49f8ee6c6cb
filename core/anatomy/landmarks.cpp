#include "anatomy/landmarks.h"

#include "anatomy/label_volume.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <algorithm>
#include <limits>
#include <optional>

namespace teesim::anatomy {

namespace {

const char* kNames[] = {"lv_apex", "mitral_centre", "mitral_normal", "tricuspid_centre", "aortic_valve_centre",
                        "aortic_root_axis", "lvot", "laa_orifice", "laa_tip", "la_centre", "rv_centre",
                        // anatomy version 2 (optional in landmark files)
                        "lv_centre", "lv_base", "ra_centre", "rvot", "pulmonic_valve_centre", "svc_junction",
                        "ivc_junction", "ascending_aorta", "ascending_aorta_axis", "descending_aorta",
                        "descending_aorta_axis", "arch_apex", "arch_axis"};
constexpr size_t kFirstOptional = 11;
const char* kDirections[] = {"mitral_normal", "aortic_root_axis", "ascending_aorta_axis", "descending_aorta_axis",
                             "arch_axis"};

template <class F>
void forEachField(Landmarks& l, F&& f) {
    Vec3* fields[] = {&l.lvApex, &l.mitralCentre, &l.mitralNormal, &l.tricuspidCentre, &l.aorticValveCentre,
                      &l.aorticRootAxis, &l.lvot, &l.laaOrifice, &l.laaTip, &l.laCentre, &l.rvCentre,
                      &l.lvCentre, &l.lvBase, &l.raCentre, &l.rvot, &l.pulmonicValveCentre, &l.svcJunction,
                      &l.ivcJunction, &l.ascendingAorta, &l.ascendingAortaAxis, &l.descendingAorta,
                      &l.descendingAortaAxis, &l.archApex, &l.archAxis};
    static_assert(std::size(fields) == std::size(kNames));
    for (size_t i = 0; i < std::size(fields); ++i) f(i, kNames[i], *fields[i]);
}

struct Accum {
    Vec3 sum = Vec3::Zero();
    size_t n = 0;
    void add(const Vec3& p) {
        sum += p;
        ++n;
    }
    Vec3 mean() const { return sum / double(std::max<size_t>(n, 1)); }
};

Accum centroidOf(const LabelVolume& v, uint8_t label) {
    Accum a;
    for (int k = 0; k < v.dims.z(); ++k)
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i)
                if (v.at(i, j, k) == label) a.add(v.worldOf(i, j, k));
    return a;
}

// Centroid of voxels of `a` with a 6-neighbour (within `reach` voxels) of `b`.
Accum interfaceCentroid(const LabelVolume& v, uint8_t a, uint8_t b, int reach = 2) {
    Accum acc;
    for (int k = 0; k < v.dims.z(); ++k)
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i) {
                if (v.at(i, j, k) != a) continue;
                bool near = false;
                for (int d = 1; d <= reach && !near; ++d) {
                    const int nb[6][3] = {{d, 0, 0}, {-d, 0, 0}, {0, d, 0}, {0, -d, 0}, {0, 0, d}, {0, 0, -d}};
                    for (const auto& o : nb) {
                        const int x = i + o[0], y = j + o[1], z = k + o[2];
                        if (v.inside(x, y, z) && v.at(x, y, z) == b) {
                            near = true;
                            break;
                        }
                    }
                }
                if (near) acc.add(v.worldOf(i, j, k));
            }
    return acc;
}

Vec3 farthestVoxel(const LabelVolume& v, uint8_t label, const Vec3& from) {
    double best = -1;
    Vec3 bestP = from;
    for (int k = 0; k < v.dims.z(); ++k)
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i)
                if (v.at(i, j, k) == label) {
                    const Vec3 p = v.worldOf(i, j, k);
                    const double d = (p - from).squaredNorm();
                    if (d > best) {
                        best = d;
                        bestP = p;
                    }
                }
    return bestP;
}

// Centroid of the voxels of `label` in the axial slab |z - zMm| <= halfMm that satisfy `keep`.
template <class Keep>
Accum slabCentroid(const LabelVolume& v, uint8_t label, double zMm, double halfMm, Keep&& keep) {
    Accum a;
    const int k0 = std::max(0, int(std::floor((zMm - halfMm - v.originMm.z()) / v.spacingMm.z())));
    const int k1 = std::min(v.dims.z() - 1, int(std::ceil((zMm + halfMm - v.originMm.z()) / v.spacingMm.z())));
    for (int k = k0; k <= k1; ++k)
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i)
                if (v.at(i, j, k) == label) {
                    const Vec3 p = v.worldOf(i, j, k);
                    if (keep(p)) a.add(p);
                }
    return a;
}

// Height of the highest axial slice holding `label`; none when it is absent.
std::optional<double> topOf(const LabelVolume& v, uint8_t label) {
    const size_t slice = size_t(v.dims.x()) * size_t(v.dims.y());
    for (int k = v.dims.z() - 1; k >= 0; --k) {
        const auto first = v.voxels.begin() + std::ptrdiff_t(size_t(k) * slice);
        if (std::find(first, first + std::ptrdiff_t(slice), label) != first + std::ptrdiff_t(slice)) return v.worldOf(0, 0, k).z();
    }
    return std::nullopt;
}

// The landmarks of the comprehensive views from labels alone; those a label map cannot
// support stay NaN (the views that need them are then unavailable).
void deriveComprehensiveLandmarks(const LabelVolume& v, Landmarks& l) {
    using namespace labels;
    const Vec3 axis = (l.lvApex - l.mitralCentre).normalized();
    const double length = (l.lvApex - l.mitralCentre).norm();
    l.lvCentre = l.mitralCentre + 0.5 * length * axis;
    l.lvBase = l.mitralCentre + kLvBaseBelowAnnulusMm * axis;
    const Accum ra = centroidOf(v, kAtriumRight);
    if (ra.n > 0) l.raCentre = ra.mean();
    const Accum svc = interfaceCentroid(v, kSuperiorVenaCava, kAtriumRight, 3);
    if (svc.n > 0) l.svcJunction = svc.mean();
    const Accum ivc = interfaceCentroid(v, kInferiorVenaCava, kAtriumRight, 3);
    if (ivc.n > 0) l.ivcJunction = ivc.mean();
    const Accum pv = interfaceCentroid(v, kPulmonaryArtery, kVentricleRight, 3);
    if (pv.n > 0) {
        l.pulmonicValveCentre = pv.mean();
        l.rvot = l.rvCentre + 0.75 * (l.pulmonicValveCentre - l.rvCentre);
    }
    // Aorta: the ascending part in the slab 35 mm above the valve in front of the LA, the
    // descending part at the LA's level behind it, the arch at the aorta's top.
    const Vec3 av = l.aorticValveCentre, la = l.laCentre;
    const Accum asc = slabCentroid(v, kAorta, av.z() + 30.0, 3.0, [&](const Vec3& p) { return p.y() > la.y(); });
    if (asc.n > 10) {
        l.ascendingAorta = asc.mean();
        l.ascendingAortaAxis = (l.ascendingAorta - av).normalized();
    }
    auto descendingAt = [&](double z) {
        return slabCentroid(v, kAorta, z, 2.0, [&](const Vec3& p) { return p.y() < la.y() - 20.0; });
    };
    const Accum desc = descendingAt(la.z()), descLow = descendingAt(la.z() - 30.0);
    if (desc.n > 10 && descLow.n > 10) {
        l.descendingAorta = desc.mean();
        l.descendingAortaAxis = (descLow.mean() - desc.mean()).normalized();
    }
    // An aorta cut off by the volume's top has no arch in the label map.
    const std::optional<double> top = topOf(v, kAorta);
    if (top && *top > la.z() + 30.0 && *top < v.worldMax().z() - 2.0 * v.spacingMm.z()) {
        const double zTop = *top;
        const Accum arch = slabCentroid(v, kAorta, zTop - 8.0, 2.0, [](const Vec3&) { return true; });
        if (arch.n > 10) {
            l.archApex = arch.mean();
            // Proximal -> distal: from the ascending (anterior) side towards the descending.
            const Accum front = slabCentroid(v, kAorta, zTop - 12.0, 2.0, [&](const Vec3& p) { return p.y() > l.archApex.y(); });
            const Accum back = slabCentroid(v, kAorta, zTop - 12.0, 2.0, [&](const Vec3& p) { return p.y() <= l.archApex.y(); });
            if (front.n > 0 && back.n > 0) {
                Vec3 a = back.mean() - front.mean();
                a.z() = 0;
                if (a.norm() > 1e-6) l.archAxis = a.normalized();
            }
            if (!l.archAxis.allFinite()) l.archApex = Vec3::Constant(kNan);
        }
    }
}

} // namespace

const std::vector<std::string>& Landmarks::names() {
    static const std::vector<std::string> n(std::begin(kNames), std::end(kNames));
    return n;
}

Vec3 Landmarks::byName(const std::string& name) const {
    Landmarks copy = *this;
    std::optional<Vec3> found;
    forEachField(copy, [&](size_t, const char* n, Vec3& p) {
        if (name == n) found = p;
    });
    if (!found) throw Error("unknown landmark '" + name + "'");
    return *found;
}

Json Landmarks::toJson() const {
    Json j = Json::object();
    Landmarks copy = *this;
    forEachField(copy, [&](size_t, const char* name, Vec3& p) {
        if (p.allFinite()) j[name] = {p.x(), p.y(), p.z()};
    });
    return j;
}

bool Landmarks::has(const std::string& name) const { return byName(name).allFinite(); }

bool Landmarks::isDirection(const std::string& name) {
    return std::find(std::begin(kDirections), std::end(kDirections), name) != std::end(kDirections);
}

Landmarks Landmarks::fromJson(const Json& j, const std::string& context) {
    Landmarks l;
    forEachField(l, [&](size_t index, const char* name, Vec3& p) {
        if (index >= kFirstOptional && !j.contains(name)) return;  // written before anatomy version 2
        const auto a = requireField<std::vector<double>>(j, name, context);
        if (a.size() != 3) throwFieldError(context, name, "must have 3 components");
        p = Vec3(a[0], a[1], a[2]);
        if (!p.allFinite()) throwFieldError(context, name, "is not finite");
        if (isDirection(name)) {
            if (p.norm() < 1e-9) throwFieldError(context, name, "is a direction of zero length");
            p.normalize();
        }
    });
    return l;
}

Landmarks deriveLandmarks(const LabelVolume& v) {
    using namespace labels;
    Landmarks l;
    l.laCentre = centroidOf(v, kAtriumLeft).mean();
    l.rvCentre = centroidOf(v, kVentricleRight).mean();

    const Accum mvValve = centroidOf(v, kValveMitral);
    l.mitralCentre = mvValve.n > 20 ? mvValve.mean() : interfaceCentroid(v, kVentricleLeft, kAtriumLeft, 3).mean();
    const Accum tvValve = centroidOf(v, kValveTricuspid);
    l.tricuspidCentre = tvValve.n > 20 ? tvValve.mean() : interfaceCentroid(v, kVentricleRight, kAtriumRight, 3).mean();
    const Accum avValve = centroidOf(v, kValveAortic);
    l.aorticValveCentre = avValve.n > 20 ? avValve.mean() : interfaceCentroid(v, kAorta, kVentricleLeft, 3).mean();

    l.lvApex = farthestVoxel(v, kVentricleLeft, l.mitralCentre);
    l.mitralNormal = (l.lvApex - l.mitralCentre).normalized();

    // Root axis: towards the aorta's voxels 8..30 mm from the valve (the ascending part).
    Accum root;
    for (int k = 0; k < v.dims.z(); ++k)
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i)
                if (v.at(i, j, k) == kAorta) {
                    const Vec3 p = v.worldOf(i, j, k);
                    const double d = (p - l.aorticValveCentre).norm();
                    if (d >= 8 && d <= 30) root.add(p);
                }
    l.aorticRootAxis = root.n > 0 ? Vec3((root.mean() - l.aorticValveCentre).normalized()) : Vec3(-l.mitralNormal);
    l.lvot = l.aorticValveCentre - 10.0 * l.aorticRootAxis;

    deriveComprehensiveLandmarks(v, l);

    const Accum laa = centroidOf(v, kAtrialAppendageLeft);
    if (laa.n > 20) {
        const Accum ostium = interfaceCentroid(v, kAtrialAppendageLeft, kAtriumLeft, 3);
        l.laaOrifice = ostium.n > 0 ? ostium.mean() : laa.mean();
        l.laaTip = farthestVoxel(v, kAtrialAppendageLeft, l.laaOrifice);
    } else {
        // No LAA label: the LA voxel farthest towards anterior-left-superior stands in.
        const Vec3 dir = Vec3(-0.75, 0.55, 0.40).normalized();
        double best = -std::numeric_limits<double>::max();
        Vec3 bestP = l.laCentre;
        for (int k = 0; k < v.dims.z(); ++k)
            for (int j = 0; j < v.dims.y(); ++j)
                for (int i = 0; i < v.dims.x(); ++i)
                    if (v.at(i, j, k) == kAtriumLeft) {
                        const Vec3 p = v.worldOf(i, j, k);
                        const double s = (p - l.laCentre).dot(dir);
                        if (s > best) {
                            best = s;
                            bestP = p;
                        }
                    }
        l.laaTip = bestP;
        l.laaOrifice = l.laCentre + 0.6 * (bestP - l.laCentre);
    }
    return l;
}

} // namespace teesim::anatomy
