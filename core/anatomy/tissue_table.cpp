#include "anatomy/tissue_table.h"

#include "common/error.h"
#include "common/json_util.h"
#include "common/resources.h"

#include <mutex>

namespace teesim::anatomy {

TissueTable TissueTable::load(const std::string& path) {
    const Json root = loadJsonFile(path);
    if (!root.is_object() || !root.contains("labels") || !root["labels"].is_array())
        throw Error(path + ": expected an object with a 'labels' array");
    TissueTable table;
    table.m_index.fill(-1);
    for (size_t n = 0; n < root["labels"].size(); ++n) {
        const Json& e = root["labels"][n];
        const std::string ctx = path + ": labels[" + std::to_string(n) + "]";
        TissueProperties t;
        t.id = requireField<int>(e, "id", ctx);
        t.name = requireField<std::string>(e, "name", ctx);
        if (t.id < 0 || t.id > 255) throwFieldError(ctx, "id", "must be in 0..255");
        if (table.m_index[t.id] >= 0) throwFieldError(ctx, "id", "duplicates id " + std::to_string(t.id));
        t.display = t.name;
        optionalField(e, "display", t.display, ctx);
        optionalField(e, "attenuation", t.attenuationDbPerCmMhz, ctx);
        optionalField(e, "impedance", t.impedanceMRayl, ctx);
        optionalField(e, "scatter_mean", t.scatterMean, ctx);
        optionalField(e, "scatter_density", t.scatterDensity, ctx);
        optionalField(e, "scatter_spread", t.scatterSpread, ctx);
        optionalField(e, "hu", t.typicalHu, ctx);
        if (e.contains("colour")) {
            const auto c = requireField<std::vector<int>>(e, "colour", ctx);
            if (c.size() != 3) throwFieldError(ctx, "colour", "must have 3 components");
            for (int i = 0; i < 3; ++i) t.colour[i] = static_cast<uint8_t>(std::clamp(c[i], 0, 255));
        }
        if (t.attenuationDbPerCmMhz < 0) throwFieldError(ctx, "attenuation", "must be >= 0");
        if (t.impedanceMRayl <= 0) throwFieldError(ctx, "impedance", "must be > 0");
        if (!(t.typicalHu >= -1024 && t.typicalHu <= 3071)) throwFieldError(ctx, "hu", "must be in -1024..3071");
        if (t.scatterDensity < 0 || t.scatterDensity > 1) throwFieldError(ctx, "scatter_density", "must be in [0, 1]");
        table.m_index[t.id] = static_cast<int>(table.m_entries.size());
        table.m_entries.push_back(t);
    }
    if (table.m_index[1] < 0) throw Error(path + ": label 1 (soft tissue) is required");
    return table;
}

const TissueTable& TissueTable::defaultTable() {
    static std::once_flag once;
    static TissueTable table;
    std::call_once(once, [] { table = load(resourcePath("tissues.json")); });
    return table;
}

const TissueProperties& TissueTable::operator[](int id) const {
    if (has(id)) return m_entries[m_index[id]];
    return m_entries[m_index[1]];
}

int TissueTable::idOf(const std::string& name) const {
    for (const auto& e : m_entries)
        if (e.name == name) return e.id;
    return -1;
}

} // namespace teesim::anatomy
