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

ViewCatalogue ViewCatalogue::load(const std::string& path) {
    const Json root = loadJsonFile(path);
    if (!root.is_object() || root.value("format", "") != "tee-view-catalogue")
        throw Error(path + ": not a view catalogue (field 'format' must be \"tee-view-catalogue\")");
    const Json views = requireField<Json>(root, "views", path);
    if (!views.is_array() || views.empty()) throw Error(path + ": field 'views' must be a non-empty array");
    const auto& landmarkNames = anatomy::Landmarks::names();
    auto checkLandmark = [&](const std::string& ctx, const std::string& field, const std::string& name) {
        if (std::find(landmarkNames.begin(), landmarkNames.end(), name) == landmarkNames.end())
            throwFieldError(ctx, field, "names an unknown landmark '" + name + "'");
    };
    const auto& tissues = anatomy::TissueTable::defaultTable();
    ViewCatalogue cat;
    for (size_t i = 0; i < views.size(); ++i) {
        const Json& v = views[i];
        const std::string ctx = path + ": views[" + std::to_string(i) + "]";
        ViewDefinition d;
        d.id = requireField<std::string>(v, "id", ctx);
        d.name = requireField<std::string>(v, "name", ctx);
        optionalField(v, "title", d.title, ctx);
        optionalField(v, "guideline", d.guideline, ctx);
        const auto range = requireField<std::vector<double>>(v, "omniplane_deg", ctx);
        if (range.size() != 2 || !(range[0] >= 0 && range[0] < range[1] && range[1] <= 180))
            throwFieldError(ctx, "omniplane_deg", "must be [min, max] within 0..180");
        d.omniplaneMinDeg = range[0];
        d.omniplaneMaxDeg = range[1];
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
        if (!d.normalAlong.empty()) checkLandmark(ctx, "normal_along", d.normalAlong);
        optionalField(v, "away", d.away, ctx);
        for (const auto& [name, mm] : d.away) checkLandmark(ctx, "away", name);
        optionalField(v, "near", d.near, ctx);
        optionalField(v, "level", d.level, ctx);
        for (const auto& [name, mm] : d.level) checkLandmark(ctx, "level", name);
        for (const auto& [name, mm] : d.near) checkLandmark(ctx, "near", name);
        optionalField(v, "must_show", d.mustShow, ctx);
        optionalField(v, "must_not_show", d.mustNotShow, ctx);
        for (const auto* list : {&d.mustShow, &d.mustNotShow})
            for (const auto& s : *list)
                if (tissues.idOf(s) < 0) throwFieldError(ctx, "must_show", "names an unknown structure '" + s + "'");
        optionalField(v, "min_fraction", d.minFraction, ctx);
        optionalField(v, "max_fraction", d.maxFraction, ctx);
        optionalField(v, "top_structure", d.topStructure, ctx);
        cat.m_views.push_back(std::move(d));
    }
    return cat;
}

const ViewCatalogue& ViewCatalogue::defaultCatalogue() {
    static std::once_flag once;
    static ViewCatalogue cat;
    std::call_once(once, [] { cat = load(resourcePath("views.json")); });
    return cat;
}

const ViewDefinition& ViewCatalogue::find(const std::string& idOrName) const {
    const std::string key = lower(idOrName);
    for (const auto& v : m_views)
        if (lower(v.id) == key || lower(v.name) == key) return v;
    std::string known;
    for (const auto& v : m_views) known += (known.empty() ? "" : ", ") + v.id;
    throw Error("unknown view '" + idOrName + "' (known: " + known + ")");
}

} // namespace teesim::views
