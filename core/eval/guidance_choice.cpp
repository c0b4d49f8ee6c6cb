#include "eval/guidance_choice.h"

#include "common/error.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <set>

namespace teesim::eval {

namespace {

GuidanceScore scoreOf(const EvalResult& result, const std::string& policy) {
    GuidanceScore s;
    for (const auto& e : result.episodes) {
        if (e.policy != policy) continue;
        s.reached += e.reached;
        s.angleDeg += e.angleDeg;
        s.positionMm += e.positionMm;
        ++s.episodes;
    }
    if (s.episodes > 0) {
        s.reached /= s.episodes;
        s.angleDeg /= s.episodes;
        s.positionMm /= s.episodes;
    }
    return s;
}

Json scoreToJson(const GuidanceScore& s) {
    return {{"reached", s.reached}, {"angle_deg", s.angleDeg}, {"position_mm", s.positionMm}, {"episodes", s.episodes}};
}

GuidanceScore scoreFromJson(const Json& j, const std::string& ctx) {
    if (!j.is_object()) throw Error(ctx + ": must be an object");
    GuidanceScore s;
    s.reached = requireField<double>(j, "reached", ctx);
    s.angleDeg = requireField<double>(j, "angle_deg", ctx);
    s.positionMm = requireField<double>(j, "position_mm", ctx);
    s.episodes = requireField<int>(j, "episodes", ctx);
    if (!(s.reached >= 0 && s.reached <= 1)) throwFieldError(ctx, "reached", "must be a share in [0, 1]");
    if (!(std::isfinite(s.angleDeg) && s.angleDeg >= 0)) throwFieldError(ctx, "angle_deg", "must be finite and >= 0");
    if (!(std::isfinite(s.positionMm) && s.positionMm >= 0)) throwFieldError(ctx, "position_mm", "must be finite and >= 0");
    if (s.episodes < 0) throwFieldError(ctx, "episodes", "must be >= 0");
    return s;
}

// Each guidance's key in model files and its name for people.
struct ModeNames {
    GuidanceMode mode;
    const char* key;
    const char* name;
};
constexpr ModeNames kModes[] = {
    {GuidanceMode::Actor, "actor", "actor"}, {GuidanceMode::Search, "search", "critic search"}, {GuidanceMode::Hybrid, "hybrid", "hybrid"}};

const ModeNames& namesOf(GuidanceMode mode) {
    for (const ModeNames& n : kModes)
        if (n.mode == mode) return n;
    throw Error("unknown guidance mode " + std::to_string(int(mode)));
}

} // namespace

const char* guidanceModeName(GuidanceMode mode) { return namesOf(mode).name; }
const char* guidanceModeKey(GuidanceMode mode) { return namesOf(mode).key; }

GuidanceMode guidanceModeFromKey(const std::string& key) {
    for (const ModeNames& n : kModes)
        if (key == n.key) return n.mode;
    throw Error("unknown guidance \"" + key + "\" (valid: actor, search, hybrid)");
}

double searchFromScore(GuidanceMode mode, const GoalConfidence* calibration) {
    switch (mode) {
    case GuidanceMode::Actor: return std::numeric_limits<double>::infinity();
    case GuidanceMode::Search: return -std::numeric_limits<double>::infinity();
    case GuidanceMode::Hybrid:
        if (!calibration) throw Error("the hybrid guidance needs the model's goal-confidence calibration (tee-cli calibrate)");
        return hybridNearScore(*calibration);
    }
    return 0;
}

namespace {
// The measured guidances of a choice, in a fixed order.
std::vector<std::pair<GuidanceMode, const GuidanceScore*>> scoresOf(const GuidanceChoice& c) {
    std::vector<std::pair<GuidanceMode, const GuidanceScore*>> v = {{GuidanceMode::Actor, &c.actor}, {GuidanceMode::Search, &c.critic}};
    if (c.hybrid) v.push_back({GuidanceMode::Hybrid, &*c.hybrid});
    return v;
}
} // namespace

std::string GuidanceChoice::summary() const {
    const std::string where = split.empty() || split == "val" ? "validation" : split + " split";
    std::string others;
    const GuidanceScore* chosen = nullptr;
    char buf[160];
    for (const auto& [m, s] : scoresOf(*this)) {
        if (m == mode) {
            chosen = s;
            continue;
        }
        std::snprintf(buf, sizeof buf, "%s%.0f %% with the %s", others.empty() ? "" : ", ", 100 * s->reached, guidanceModeName(m));
        others += buf;
    }
    if (!chosen) return std::string(modeName()) + " (" + where + ")";
    std::snprintf(buf, sizeof buf, "%s (%s: %.0f %% of goals reached vs ", modeName(), where.c_str(), 100 * chosen->reached);
    return buf + others + ")";
}

std::string GuidanceChoice::markdown() const {
    std::string md = "| guidance | reached | angle error (deg) | position error (mm) | episodes |\n|---|---|---|---|---|\n";
    char buf[200];
    for (const auto& [m, s] : scoresOf(*this)) {
        std::snprintf(buf, sizeof buf, "| %s%s | %.0f %% | %.2f | %.2f | %d |\n", guidanceModeName(m), m == mode ? " (default)" : "",
                      100 * s->reached, s->angleDeg, s->positionMm, s->episodes);
        md += buf;
    }
    return md;
}

Json GuidanceChoice::toJson() const {
    Json j = {{"mode", guidanceModeKey(mode)}, {"actor", scoreToJson(actor)}, {"search", scoreToJson(critic)},
              {"cohort", cohort}, {"split", split}, {"patients", patients}, {"runs", runs}, {"seed", seed}};
    if (hybrid) j["hybrid"] = scoreToJson(*hybrid);
    return j;
}

GuidanceChoice GuidanceChoice::fromJson(const Json& j, const std::string& ctx) {
    if (!j.is_object()) throw Error(ctx + ": the default guidance must be an object");
    GuidanceChoice c;
    const std::string mode = requireField<std::string>(j, "mode", ctx);
    try {
        c.mode = guidanceModeFromKey(mode);
    } catch (const Error& e) {
        throwFieldError(ctx, "mode", e.what());
    }
    c.actor = scoreFromJson(requireField<Json>(j, "actor", ctx), ctx + ": actor");
    c.critic = scoreFromJson(requireField<Json>(j, "search", ctx), ctx + ": search");
    if (j.contains("hybrid")) c.hybrid = scoreFromJson(j.at("hybrid"), ctx + ": hybrid");
    if (c.mode == GuidanceMode::Hybrid && !c.hybrid) throwFieldError(ctx, "hybrid", "is missing for the hybrid mode");
    optionalField(j, "cohort", c.cohort, ctx);
    optionalField(j, "split", c.split, ctx);
    optionalField(j, "patients", c.patients, ctx);
    optionalField(j, "runs", c.runs, ctx);
    optionalField(j, "seed", c.seed, ctx);
    return c;
}

GuidanceChoice chooseGuidance(const EvalResult& result, const std::string& actorName, const std::string& searchName,
                              const std::string& hybridName) {
    GuidanceChoice c;
    c.actor = scoreOf(result, actorName);
    c.critic = scoreOf(result, searchName);
    if (!hybridName.empty()) c.hybrid = scoreOf(result, hybridName);
    std::set<std::string> patients;
    for (const auto& e : result.episodes)
        if (e.policy == actorName || e.policy == searchName || (!hybridName.empty() && e.policy == hybridName)) patients.insert(e.patient);
    c.patients = int(patients.size());
    for (const auto& [name, s] : {std::pair<const std::string&, const GuidanceScore*>{actorName, &c.actor}, {searchName, &c.critic}})
        if (s->episodes == 0) throw Error("choosing the default guidance: no episodes of '" + name + "'");
    if (c.hybrid && c.hybrid->episodes == 0) throw Error("choosing the default guidance: no episodes of '" + hybridName + "'");
    // The most goals reached; within a tie, the lower angle error.
    c.mode = GuidanceMode::Actor;
    const GuidanceScore* best = &c.actor;
    for (const auto& [m, s] : scoresOf(c)) {
        if (m == GuidanceMode::Actor) continue;
        const bool tie = std::abs(s->reached - best->reached) <= kGuidanceTieShare;
        if ((!tie && s->reached > best->reached) || (tie && s->angleDeg <= best->angleDeg)) {
            best = s;
            c.mode = m;
        }
    }
    return c;
}

std::optional<GuidanceChoice> recordedGuidance(const Json& extra, const std::string& context) {
    if (!extra.is_object() || !extra.contains(kDefaultGuidanceKey)) return std::nullopt;
    return GuidanceChoice::fromJson(extra.at(kDefaultGuidanceKey), context + ": " + kDefaultGuidanceKey);
}

GuidanceMode defaultGuidanceMode(const std::optional<GuidanceChoice>& recorded) { return recorded ? recorded->mode : GuidanceMode::Search; }

} // namespace teesim::eval
