#include "anatomy/landmarks.h"

#include "anatomy/label_volume.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <limits>
#include <optional>

namespace teesim::anatomy {

namespace {

const char* kNames[] = {"lv_apex", "mitral_centre", "mitral_normal", "tricuspid_centre", "aortic_valve_centre",
                        "aortic_root_axis", "lvot", "laa_orifice", "laa_tip", "la_centre", "rv_centre"};

template <class F>
void forEachField(Landmarks& l, F&& f) {
    Vec3* fields[] = {&l.lvApex, &l.mitralCentre, &l.mitralNormal, &l.tricuspidCentre, &l.aorticValveCentre,
                      &l.aorticRootAxis, &l.lvot, &l.laaOrifice, &l.laaTip, &l.laCentre, &l.rvCentre};
    for (size_t i = 0; i < std::size(fields); ++i) f(kNames[i], *fields[i]);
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

} // namespace

const std::vector<std::string>& Landmarks::names() {
    static const std::vector<std::string> n(std::begin(kNames), std::end(kNames));
    return n;
}

Vec3 Landmarks::byName(const std::string& name) const {
    Landmarks copy = *this;
    std::optional<Vec3> found;
    forEachField(copy, [&](const char* n, Vec3& p) {
        if (name == n) found = p;
    });
    if (!found) throw Error("unknown landmark '" + name + "'");
    return *found;
}

Json Landmarks::toJson() const {
    Json j = Json::object();
    Landmarks copy = *this;
    forEachField(copy, [&](const char* name, Vec3& p) { j[name] = {p.x(), p.y(), p.z()}; });
    return j;
}

Landmarks Landmarks::fromJson(const Json& j, const std::string& context) {
    Landmarks l;
    forEachField(l, [&](const char* name, Vec3& p) {
        const auto a = requireField<std::vector<double>>(j, name, context);
        if (a.size() != 3) throwFieldError(context, name, "must have 3 components");
        p = Vec3(a[0], a[1], a[2]);
        if (!p.allFinite()) throwFieldError(context, name, "is not finite");
    });
    l.mitralNormal.normalize();
    l.aorticRootAxis.normalize();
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
