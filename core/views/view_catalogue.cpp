#include "views/view_catalogue.h"

#include "anatomy/landmarks.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "common/json_util.h"
#include "common/resources.h"

#include <algorithm>
#include <cctype>
#include <mutex>

namespace teesim::views {

namespace {
std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return s;
}
} // namespace

bool DofRanges::empty() const {
    for (const auto& r : range)
        if (r) return false;
    return true;
}

std::vector<std::string> ViewDefinition::landmarks() const {
    std::vector<std::string> out;
    for (const auto& [n, w] : inPlane) out.push_back(n);
    for (const auto& n : sectorCentre) out.push_back(n);
    if (!normalAlong.empty()) out.push_back(normalAlong);
    if (!inPlaneAxis.empty()) out.push_back(inPlaneAxis);
    for (const auto* m : {&away, &level, &near})
        for (const auto& [n, mm] : *m) out.push_back(n);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
}

namespace {

// {"advance_mm": [lo, hi], "rotation_deg": ..., "anteflex_deg": ..., "lateral_flex_deg": ...}
DofRanges parseRanges(const Json& j, const std::string& ctx, const std::string& field) {
    static const std::pair<const char*, int> kKeys[] = {
        {"advance_mm", 0}, {"rotation_deg", 1}, {"anteflex_deg", 3}, {"lateral_flex_deg", 4}};
    if (!j.is_object()) throwFieldError(ctx, field, "must be an object of [min, max] ranges");
    DofRanges r;
    for (const auto& [key, value] : j.items()) {
        int index = -1;
        for (const auto& [name, i] : kKeys)
            if (key == name) index = i;
        if (index < 0)
            throwFieldError(ctx, field, "names an unknown DOF '" + key +
                                            "' (advance_mm, rotation_deg, anteflex_deg, lateral_flex_deg; the omniplane has omniplane_deg)");
        if (!value.is_array() || value.size() != 2 || !value[0].is_number() || !value[1].is_number() ||
            !(value[0].get<double>() <= value[1].get<double>()))
            throwFieldError(ctx, field + "." + key, "must be [min, max] with min <= max");
        r.range[size_t(index)] = std::array<double, 2>{value[0].get<double>(), value[1].get<double>()};
    }
    return r;
}

// The manoeuvre that reaches a view: its neighbour, the DOF changes it allows, ranges relative
// to other views and absolute bounds.
void parseManoeuvre(const Json& v, const std::string& ctx, ViewDefinition& d) {
    optionalField(v, "from", d.from, ctx);
    optionalField(v, "manoeuvre", d.manoeuvre, ctx);
    if (!d.from.empty()) {
        d.relativeTo.push_back({d.from, v.contains("deltas") ? parseRanges(v["deltas"], ctx, "deltas") : DofRanges{}});
    } else if (v.contains("deltas")) {
        throwFieldError(ctx, "deltas", "needs 'from' (the view the deltas start at)");
    }
    if (v.contains("relative_to")) {
        if (!v["relative_to"].is_object()) throwFieldError(ctx, "relative_to", "must map view ids to ranges");
        for (const auto& [other, ranges] : v["relative_to"].items())
            d.relativeTo.push_back({other, parseRanges(ranges, ctx, "relative_to." + other)});
    }
    if (v.contains("bounds")) d.bounds = parseRanges(v["bounds"], ctx, "bounds");
}

// One entry of views.json; throws naming `views[i] (id)` and the field.
ViewDefinition parseView(const Json& v, size_t i, const std::string& path, const std::vector<std::string>& groups) {
    const auto& landmarkNames = anatomy::Landmarks::names();
    auto checkLandmark = [&](const std::string& ctx, const std::string& field, const std::string& name) {
        if (std::find(landmarkNames.begin(), landmarkNames.end(), name) == landmarkNames.end())
            throwFieldError(ctx, field, "names an unknown landmark '" + name + "'");
    };
    auto checkDirection = [&](const std::string& ctx, const std::string& field, const std::string& name) {
        checkLandmark(ctx, field, name);
        if (!anatomy::Landmarks::isDirection(name)) throwFieldError(ctx, field, "'" + name + "' is a point, not a direction");
    };
    const auto& tissues = anatomy::TissueTable::defaultTable();
    auto checkStructure = [&](const std::string& ctx, const std::string& field, const std::string& s) {
        if (tissues.idOf(s) < 0) throwFieldError(ctx, field, "names an unknown structure '" + s + "'");
    };
    ViewDefinition d;
    std::string ctx = path + ": views[" + std::to_string(i) + "]";
    d.id = requireField<std::string>(v, "id", ctx);
    ctx += " (" + d.id + ")";
    d.name = requireField<std::string>(v, "name", ctx);
    optionalField(v, "title", d.title, ctx);
    optionalField(v, "group", d.group, ctx);
    if (!groups.empty() && std::find(groups.begin(), groups.end(), d.group) == groups.end())
        throwFieldError(ctx, "group", "names an unknown group '" + d.group + "'");
    optionalField(v, "guideline", d.guideline, ctx);
    const auto range = requireField<std::vector<double>>(v, "omniplane_deg", ctx);
    if (range.size() != 2 || !(range[0] >= 0 && range[0] < range[1] && range[1] <= 180))
        throwFieldError(ctx, "omniplane_deg", "must be a non-empty range [min, max] with 0 <= min < max <= 180");
    d.omniplaneMinDeg = range[0];
    d.omniplaneMaxDeg = range[1];
    parseManoeuvre(v, ctx, d);
    d.inPlane = requireField<std::map<std::string, double>>(v, "in_plane", ctx);
    if (d.inPlane.empty()) throwFieldError(ctx, "in_plane", "must name at least one landmark");
    for (const auto& [name, w] : d.inPlane) {
        checkLandmark(ctx, "in_plane", name);
        if (!(w > 0)) throwFieldError(ctx, "in_plane", "weights must be > 0");
    }
    if (v.contains("sector_centre") && v["sector_centre"].is_string())
        d.sectorCentre = {v["sector_centre"].get<std::string>()};
    else
        d.sectorCentre = requireField<std::vector<std::string>>(v, "sector_centre", ctx);
    if (d.sectorCentre.empty()) throwFieldError(ctx, "sector_centre", "must name a landmark");
    for (const auto& name : d.sectorCentre) checkLandmark(ctx, "sector_centre", name);
    optionalField(v, "normal_along", d.normalAlong, ctx);
    if (!d.normalAlong.empty()) checkDirection(ctx, "normal_along", d.normalAlong);
    optionalField(v, "in_plane_axis", d.inPlaneAxis, ctx);
    if (!d.inPlaneAxis.empty()) checkDirection(ctx, "in_plane_axis", d.inPlaneAxis);
    optionalField(v, "away", d.away, ctx);
    for (const auto& [name, mm] : d.away) checkLandmark(ctx, "away", name);
    optionalField(v, "near", d.near, ctx);
    optionalField(v, "level", d.level, ctx);
    for (const auto& [name, mm] : d.level) checkLandmark(ctx, "level", name);
    for (const auto& [name, mm] : d.near) checkLandmark(ctx, "near", name);
    optionalField(v, "must_show", d.mustShow, ctx);
    optionalField(v, "must_not_show", d.mustNotShow, ctx);
    if (d.mustShow.empty()) throwFieldError(ctx, "must_show", "must name the structures the view shows");
    for (const auto& s : d.mustShow) checkStructure(ctx, "must_show", s);
    for (const auto& s : d.mustNotShow) checkStructure(ctx, "must_not_show", s);
    optionalField(v, "requires_labels", d.requiresLabels, ctx);
    for (const auto& s : d.requiresLabels) checkStructure(ctx, "requires_labels", s);
    optionalField(v, "min_fraction", d.minFraction, ctx);
    optionalField(v, "min_fractions", d.minFractions, ctx);
    for (const auto& [name, share] : d.minFractions) {
        if (std::find(d.mustShow.begin(), d.mustShow.end(), name) == d.mustShow.end())
            throwFieldError(ctx, "min_fractions", name + " is not one of the view's must_show structures");
        if (!(share > 0 && share < 1)) throwFieldError(ctx, "min_fractions", name + "'s share must lie in (0, 1)");
    }
    optionalField(v, "max_fraction", d.maxFraction, ctx);
    optionalField(v, "top_structure", d.topStructure, ctx);
    if (!d.topStructure.empty()) checkStructure(ctx, "top_structure", d.topStructure);
    return d;
}

} // namespace

ViewCatalogue ViewCatalogue::load(const std::string& path) {
    const Json root = loadJsonFile(path);
    if (!root.is_object() || root.value("format", Json()) != "tee-view-catalogue")
        throw Error(path + ": not a view catalogue (field 'format' must be \"tee-view-catalogue\")");
    const Json views = requireField<Json>(root, "views", path);
    if (!views.is_array() || views.empty()) throw Error(path + ": field 'views' must be a non-empty array");
    const auto& tissues = anatomy::TissueTable::defaultTable();
    ViewCatalogue cat;
    optionalField(root, "groups", cat.m_groups, path);
    optionalField(root, "stand_ins", cat.m_standIns, path);
    for (const auto& [a, b] : cat.m_standIns)
        for (const auto& s : {a, b})
            if (tissues.idOf(s) < 0) throwFieldError(path, "stand_ins", "names an unknown structure '" + s + "'");
    for (size_t i = 0; i < views.size(); ++i) {
        ViewDefinition d = parseView(views[i], i, path, cat.m_groups);
        for (const auto& other : cat.m_views)
            if (other.id == d.id) throwFieldError(path + ": views[" + std::to_string(i) + "] (" + d.id + ")", "id", "repeats an earlier view's id");
        cat.m_views.push_back(std::move(d));
    }
    // Manoeuvres name views of this file, earlier ones (so the planner can go in file order
    // and no manoeuvre chain loops).
    for (size_t i = 0; i < cat.m_views.size(); ++i) {
        const ViewDefinition& d = cat.m_views[i];
        const std::string ctx = path + ": views[" + std::to_string(i) + "] (" + d.id + ")";
        for (const auto& c : d.relativeTo) {
            size_t j = 0;
            while (j < cat.m_views.size() && cat.m_views[j].id != c.viewId) ++j;
            const std::string field = c.viewId == d.from ? "from" : "relative_to";
            if (j == cat.m_views.size()) throwFieldError(ctx, field, "names an unknown view '" + c.viewId + "'");
            if (j >= i) throwFieldError(ctx, field, "names '" + c.viewId + "', which must be defined before this view");
        }
    }
    return cat;
}

std::vector<const ViewDefinition*> ViewCatalogue::group(const std::string& name) const {
    std::vector<const ViewDefinition*> out;
    for (const auto& v : m_views)
        if (v.group == name) out.push_back(&v);
    return out;
}

std::string ViewCatalogue::standInFor(const std::string& name) const {
    const auto it = m_standIns.find(name);
    return it == m_standIns.end() ? std::string() : it->second;
}

const ViewCatalogue& ViewCatalogue::defaultCatalogue() {
    static std::once_flag once;
    static ViewCatalogue cat;
    std::call_once(once, [] { cat = load(resourcePath("views.json")); });
    return cat;
}

const ViewDefinition* ViewCatalogue::findOrNull(const std::string& idOrName) const {
    const std::string key = lower(idOrName);
    for (const auto& v : m_views)
        if (lower(v.id) == key || lower(v.name) == key) return &v;
    return nullptr;
}

const ViewDefinition& ViewCatalogue::find(const std::string& idOrName) const {
    if (const ViewDefinition* v = findOrNull(idOrName)) return *v;
    std::string known;
    for (const auto& v : m_views) known += (known.empty() ? "" : ", ") + v.id;
    throw Error("unknown view '" + idOrName + "' (known: " + known + ")");
}

} // namespace teesim::views
