#include "curriculum/curriculum.h"

#include "anatomy/cohort.h"
#include "common/error.h"
#include "common/resources.h"
#include "views/view_catalogue.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

namespace teesim::curriculum {

namespace {

const std::set<std::string> kTopFields = {"format", "version", "id", "title", "description", "cohort", "defaults", "tasks"};
const std::set<std::string> kTaskFields = {"id",    "title",    "patient",      "goal_view", "goal_source", "template_patient",
                                           "start", "guidance", "time_limit_s", "pass"};
const std::set<std::string> kPassFields = {"position_mm", "angle_deg"};

void refuseUnknownFields(const Json& j, const std::set<std::string>& known, const std::string& context) {
    teesim::refuseUnknownFields(j, known, "a curriculum field", context);
}

double positiveNumber(const Json& j, const std::string& key, double fallback, double max, const std::string& context) {
    double v = fallback;
    optionalField(j, key, v, context);
    if (!(std::isfinite(v) && v > 0 && v <= max))
        throwFieldError(context, key, "must be a number above 0 and at most " + std::to_string(int(max)));
    return v;
}

const views::ViewDefinition& knownView(const std::string& id, const std::string& key, const std::string& context) {
    const auto* v = views::ViewCatalogue::defaultCatalogue().findOrNull(id);
    if (!v) {
        std::string list;
        for (const auto& d : views::ViewCatalogue::defaultCatalogue().views()) list += (list.empty() ? "" : ", ") + d.id;
        throwFieldError(context, key, "names an unknown view '" + id + "' (known: " + list + ")");
    }
    return *v;
}

void knownPatient(const anatomy::Cohort& cohort, const std::string& id, const std::string& key, const std::string& context) {
    try {
        cohort.entry(id);
    } catch (const Error& e) {
        throwFieldError(context, key, "names no patient of the " + cohort.config().name + " cohort ('" + id + "')");
    }
}

// One task from the curriculum's defaults overlaid with the task's own fields.
CurriculumTask parseTask(const Json& merged, const anatomy::Cohort& cohort, const std::string& context) {
    refuseUnknownFields(merged, kTaskFields, context);
    CurriculumTask t;
    t.id = requireField<std::string>(merged, "id", context);
    if (t.id.empty()) throwFieldError(context, "id", "must not be empty");
    optionalField(merged, "title", t.title, context);
    t.patient = requireField<std::string>(merged, "patient", context);
    knownPatient(cohort, t.patient, "patient", context);
    t.goalView = knownView(requireField<std::string>(merged, "goal_view", context), "goal_view", context).id;
    std::string source = "patient";
    optionalField(merged, "goal_source", source, context);
    if (source == "template") {
        t.templatePatient = requireField<std::string>(merged, "template_patient", context);
        knownPatient(cohort, t.templatePatient, "template_patient", context);
        if (t.templatePatient == t.patient)
            throwFieldError(context, "template_patient", "is the task's own patient (use \"goal_source\": \"patient\")");
    } else if (source == "patient") {
        if (merged.contains("template_patient"))
            throwFieldError(context, "template_patient", "is given but \"goal_source\" is \"patient\" (set it to \"template\")");
    } else {
        throwFieldError(context, "goal_source", "must be \"patient\" or \"template\" (not '" + source + "')");
    }
    optionalField(merged, "start", t.start, context);
    if (t.start != kNeutralStart) t.start = knownView(t.start, "start", context).id;
    optionalField(merged, "guidance", t.guidance, context);
    t.timeLimitS = positiveNumber(merged, "time_limit_s", t.timeLimitS, kMaxTimeLimitS, context);
    if (merged.contains("pass")) {
        const Json& p = merged.at("pass");
        const std::string pc = context + ": pass";
        if (!p.is_object()) throwFieldError(context, "pass", "must be an object {\"position_mm\": .., \"angle_deg\": ..}");
        refuseUnknownFields(p, kPassFields, pc);
        t.pass.positionMm = positiveNumber(p, "position_mm", t.pass.positionMm, 100, pc);
        t.pass.angleDeg = positiveNumber(p, "angle_deg", t.pass.angleDeg, 180, pc);
    }
    return t;
}

} // namespace

const CurriculumTask& Curriculum::task(const std::string& id) const {
    const int i = taskIndex(id);
    if (i < 0) throw Error("curriculum '" + this->id + "' has no task '" + id + "'");
    return tasks[size_t(i)];
}

int Curriculum::taskIndex(const std::string& id) const {
    for (size_t i = 0; i < tasks.size(); ++i)
        if (tasks[i].id == id) return int(i);
    return -1;
}

Curriculum parseCurriculum(const Json& j, const std::string& source) {
    requireFormatAndVersion(j, kCurriculumFormat, kCurriculumFormatVersion, "curriculum", source);
    refuseUnknownFields(j, kTopFields, source);
    Curriculum c;
    c.id = requireField<std::string>(j, "id", source);
    if (c.id.empty()) throwFieldError(source, "id", "must not be empty");
    c.title = requireField<std::string>(j, "title", source);
    optionalField(j, "description", c.description, source);
    optionalField(j, "cohort", c.cohort, source);
    std::shared_ptr<anatomy::Cohort> cohort;
    try {
        cohort = anatomy::Cohort::byName(c.cohort);
    } catch (const Error& e) {
        throwFieldError(source, "cohort", e.what());
    }
    Json defaults = Json::object();
    if (j.contains("defaults")) {
        defaults = j.at("defaults");
        if (!defaults.is_object()) throwFieldError(source, "defaults", "must be an object of task fields");
        if (defaults.contains("id")) throwFieldError(source + ": defaults", "id", "belongs to each task");
        refuseUnknownFields(defaults, kTaskFields, source + ": defaults");
    }
    const Json& tasks = j.contains("tasks") ? j.at("tasks") : Json();
    if (!tasks.is_array() || tasks.empty()) throwFieldError(source, "tasks", "must be a non-empty array of tasks");
    std::set<std::string> ids;
    for (size_t i = 0; i < tasks.size(); ++i) {
        const Json& own = tasks[i];
        std::string context = source + ": task " + std::to_string(i + 1);
        if (!own.is_object()) throw Error(context + ": must be an object");
        if (own.contains("id") && own.at("id").is_string()) context += " '" + own.at("id").get<std::string>() + "'";
        Json merged = defaults;
        merged.update(own);
        CurriculumTask t = parseTask(merged, *cohort, context);
        if (!ids.insert(t.id).second) throwFieldError(context, "id", "repeats an earlier task's id");
        c.tasks.push_back(std::move(t));
    }
    return c;
}

Curriculum loadCurriculum(const std::string& path) {
    Curriculum c = parseCurriculum(loadJsonFile(path), path);
    c.path = path;
    return c;
}

std::vector<Curriculum> loadCurricula(const std::vector<std::string>& dirs, std::vector<std::string>& errors) {
    namespace fs = std::filesystem;
    std::vector<std::string> files;
    for (const auto& dir : dirs) {
        std::vector<std::string> inDir;
        std::error_code ec;
        for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
            if (it->path().extension() == ".json") inDir.push_back(it->path().string());
        if (ec) errors.push_back(dir + ": cannot list the curricula (" + ec.message() + ")");
        std::sort(inDir.begin(), inDir.end());
        files.insert(files.end(), inDir.begin(), inDir.end());
    }
    std::vector<Curriculum> out;
    for (const auto& f : files) {
        try {
            Curriculum c = loadCurriculum(f);
            const bool repeated = std::any_of(out.begin(), out.end(), [&](const Curriculum& o) { return o.id == c.id; });
            if (repeated) throw Error(f + ": field 'id': '" + c.id + "' is another curriculum's id");
            out.push_back(std::move(c));
        } catch (const Error& e) {
            errors.push_back(e.what());
        }
    }
    return out;
}

std::string shippedCurriculaDir() { return resourcePath("curricula"); }

std::string taskTitle(const CurriculumTask& t) {
    if (!t.title.empty()) return t.title;
    const auto& v = views::ViewCatalogue::defaultCatalogue().find(t.goalView);
    return v.name + " — " + v.title;
}

} // namespace teesim::curriculum
