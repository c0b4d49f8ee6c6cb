#include "eval/guidance_choice.h"

#include "common/error.h"

#include <cmath>
#include <cstdio>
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

} // namespace

std::string GuidanceChoice::summary() const {
    char buf[160];
    const GuidanceScore& chosen = search ? critic : actor;
    const GuidanceScore& other = search ? actor : critic;
    const std::string where = split.empty() || split == "val" ? "validation" : split + " split";
    std::snprintf(buf, sizeof buf, "%s (%s: %.0f %% of goals reached vs %.0f %% with the %s)", modeName(), where.c_str(),
                  100 * chosen.reached, 100 * other.reached,
                  search ? "actor" : "critic search");
    return buf;
}

std::string GuidanceChoice::markdown() const {
    std::string md = "| guidance | reached | angle error (deg) | position error (mm) | episodes |\n|---|---|---|---|---|\n";
    char buf[200];
    for (const auto& [name, s] : {std::pair<const char*, const GuidanceScore&>{"actor", actor}, {"critic search", critic}}) {
        std::snprintf(buf, sizeof buf, "| %s%s | %.0f %% | %.2f | %.2f | %d |\n", name,
                      (std::string(name) == modeName()) ? " (default)" : "", 100 * s.reached, s.angleDeg, s.positionMm, s.episodes);
        md += buf;
    }
    return md;
}

Json GuidanceChoice::toJson() const {
    return {{"mode", search ? "search" : "actor"}, {"actor", scoreToJson(actor)}, {"search", scoreToJson(critic)},
            {"cohort", cohort}, {"split", split}, {"patients", patients}, {"runs", runs}, {"seed", seed}};
}

GuidanceChoice GuidanceChoice::fromJson(const Json& j, const std::string& ctx) {
    if (!j.is_object()) throw Error(ctx + ": the default guidance must be an object");
    GuidanceChoice c;
    const std::string mode = requireField<std::string>(j, "mode", ctx);
    if (mode != "search" && mode != "actor") throwFieldError(ctx, "mode", "must be \"search\" or \"actor\" (got \"" + mode + "\")");
    c.search = mode == "search";
    c.actor = scoreFromJson(requireField<Json>(j, "actor", ctx), ctx + ": actor");
    c.critic = scoreFromJson(requireField<Json>(j, "search", ctx), ctx + ": search");
    optionalField(j, "cohort", c.cohort, ctx);
    optionalField(j, "split", c.split, ctx);
    optionalField(j, "patients", c.patients, ctx);
    optionalField(j, "runs", c.runs, ctx);
    optionalField(j, "seed", c.seed, ctx);
    return c;
}

GuidanceChoice chooseGuidance(const EvalResult& result, const std::string& actorName, const std::string& searchName) {
    GuidanceChoice c;
    c.actor = scoreOf(result, actorName);
    c.critic = scoreOf(result, searchName);
    std::set<std::string> patients;
    for (const auto& e : result.episodes)
        if (e.policy == actorName || e.policy == searchName) patients.insert(e.patient);
    c.patients = int(patients.size());
    if (c.actor.episodes == 0 || c.critic.episodes == 0)
        throw Error("choosing the default guidance: no episodes of '" + (c.actor.episodes == 0 ? actorName : searchName) + "'");
    if (std::abs(c.actor.reached - c.critic.reached) > kGuidanceTieShare)
        c.search = c.critic.reached > c.actor.reached;
    else
        c.search = c.critic.angleDeg <= c.actor.angleDeg;
    return c;
}

std::optional<GuidanceChoice> recordedGuidance(const Json& extra, const std::string& context) {
    if (!extra.is_object() || !extra.contains(kDefaultGuidanceKey)) return std::nullopt;
    return GuidanceChoice::fromJson(extra.at(kDefaultGuidanceKey), context + ": " + kDefaultGuidanceKey);
}

} // namespace teesim::eval
