#include "curriculum/custom_goals.h"

#include "anatomy/cohort.h"
#include "common/atomic_file.h"
#include "common/error.h"
#include "common/time_stamp.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <filesystem>
#include <set>

namespace teesim::curriculum {

namespace fs = std::filesystem;

namespace {
const std::set<std::string> kTopFields = {"format", "version", "goals"};
const std::set<std::string> kGoalFields = {"name", "cohort", "patient", "pose", "view", "image", "source", "created"};

// A plain file name in the goals' folder (no path parts: a goals file never points elsewhere).
void checkImageName(const std::string& name, const std::string& context) {
    if (name.empty() || name.find('/') != std::string::npos || name.find('\\') != std::string::npos || name == "." || name == "..")
        throwFieldError(context, "image", "must be a file name in the goals' folder (got '" + name + "')");
}

CustomGoal parseGoal(const Json& g, const std::string& context) {
    if (!g.is_object()) throw Error(context + ": must be an object");
    refuseUnknownFields(g, kGoalFields, "a goal field", context);
    CustomGoal out;
    out.name = requireField<std::string>(g, "name", context);
    if (out.name.empty() || out.name.size() > kMaxGoalNameChars)
        throwFieldError(context, "name", "must have 1 to " + std::to_string(kMaxGoalNameChars) + " characters");
    optionalField(g, "cohort", out.cohort, context);
    optionalField(g, "patient", out.patient, context);
    if (g.contains("pose")) {
        const auto v = requireField<std::vector<double>>(g, "pose", context);
        if (v.size() != size_t(probe::ProbeState::kDof)) throwFieldError(context, "pose", "must have 5 numbers (advance mm, then 4 angles in degrees)");
        for (double x : v)
            if (!std::isfinite(x)) throwFieldError(context, "pose", "must be finite");
        out.pose = probe::ProbeState::fromArray({v[0], v[1], v[2], v[3], v[4]});
        if (out.patient.empty()) throwFieldError(context, "patient", "is needed with a pose (the patient the pose is on)");
        try {
            anatomy::Cohort::byName(out.cohort)->entry(out.patient);
        } catch (const Error&) {
            throwFieldError(context, "patient", "names no patient of the '" + out.cohort + "' cohort ('" + out.patient + "')");
        }
    } else if (!out.patient.empty()) {
        throwFieldError(context, "pose", "is missing: a goal on a patient needs its pose (an image-only goal names no patient)");
    }
    optionalField(g, "view", out.view, context);
    if (g.contains("view") && out.view.empty()) throwFieldError(context, "view", "must name a library view (e.g. me_laa)");
    if (!out.view.empty() && !out.pose) throwFieldError(context, "view", "needs a pose: a goal at a library view is on a patient");
    out.image = requireField<std::string>(g, "image", context);
    checkImageName(out.image, context);
    optionalField(g, "source", out.source, context);
    optionalField(g, "created", out.created, context);
    return out;
}
} // namespace

std::vector<const CustomGoal*> CustomGoals::forPatient(const std::string& cohort, const std::string& patient) const {
    std::vector<const CustomGoal*> out;
    for (const auto& g : goals)
        if (!g.hasPose() || (g.cohort == cohort && g.patient == patient)) out.push_back(&g);
    return out;
}

const CustomGoal* CustomGoals::find(const std::string& name) const {
    for (const auto& g : goals)
        if (g.name == name) return &g;
    return nullptr;
}

std::string CustomGoals::folder() const { return fs::path(path).parent_path().string(); }
std::string CustomGoals::imagePath(const CustomGoal& g) const { return (fs::path(folder()) / g.image).string(); }

CustomGoals parseCustomGoals(const Json& j, const std::string& source) {
    requireFormatAndVersion(j, kGoalsFormat, kGoalsFormatVersion, "goals file", source);
    refuseUnknownFields(j, kTopFields, "a goals-file field", source);
    CustomGoals out;
    out.path = source;
    const Json list = requireField<Json>(j, "goals", source);
    if (!list.is_array()) throwFieldError(source, "goals", "must be an array");
    std::set<std::string> names;
    for (size_t i = 0; i < list.size(); ++i) {
        const std::string context = source + ": goal " + std::to_string(i + 1) +
                                    (list[i].is_object() && list[i].contains("name") && list[i]["name"].is_string()
                                         ? " '" + list[i]["name"].get<std::string>() + "'" : std::string());
        CustomGoal g = parseGoal(list[i], context);
        if (!names.insert(g.name).second) throwFieldError(context, "name", "repeats an earlier goal's name");
        out.goals.push_back(std::move(g));
    }
    return out;
}

CustomGoals loadCustomGoals(const std::string& path) {
    if (!fs::exists(path)) {
        CustomGoals none;
        none.path = path;
        return none;
    }
    CustomGoals out = parseCustomGoals(loadJsonFile(path), path);
    for (const auto& g : out.goals)
        if (!fs::exists(out.imagePath(g)))
            throw Error(path + ": goal '" + g.name + "': its image " + out.imagePath(g) + " is missing");
    return out;
}

Json customGoalsToJson(const CustomGoals& goals) {
    Json list = Json::array();
    for (const auto& g : goals.goals) {
        Json j = {{"name", g.name}, {"image", g.image}};
        if (g.hasPose()) {
            j["cohort"] = g.cohort;
            j["patient"] = g.patient;
            j["pose"] = g.pose->toArray();
            if (!g.view.empty()) j["view"] = g.view;
        }
        if (!g.source.empty()) j["source"] = g.source;
        if (!g.created.empty()) j["created"] = g.created;
        list.push_back(j);
    }
    return {{"format", kGoalsFormat}, {"version", kGoalsFormatVersion}, {"goals", list}};
}

CustomGoal addCustomGoal(CustomGoals& goals, CustomGoal goal, const cv::Mat& image) {
    return addCustomGoals(goals, {std::move(goal)}, {image}).front();
}

namespace {
// Refuses a goal that cannot be stored: its name (empty, too long, taken) or its image.
void checkNewGoal(const CustomGoals& goals, const std::set<std::string>& batchNames, const CustomGoal& goal, const cv::Mat& image) {
    if (goal.name.empty() || goal.name.size() > kMaxGoalNameChars)
        throw Error("a goal's name must have 1 to " + std::to_string(kMaxGoalNameChars) + " characters");
    if (goals.find(goal.name)) throw Error("a goal named '" + goal.name + "' exists already in " + goals.path);
    if (batchNames.count(goal.name)) throw Error("the goal name '" + goal.name + "' is given twice in one batch");
    if (image.empty() || image.type() != CV_8UC1) throw Error("goal '" + goal.name + "': no image to store");
}

// Names each goal's image "goal-<n>.png" with an n that no goal uses and no file has.
void nameImages(const CustomGoals& goals, std::vector<CustomGoal>& added) {
    std::set<std::string> used;
    for (const auto& g : goals.goals) used.insert(g.image);
    int n = int(goals.goals.size()) + 1;
    for (auto& goal : added) {
        for (;; ++n) {
            goal.image = "goal-" + std::to_string(n) + ".png";
            if (!used.count(goal.image) && !fs::exists(goals.imagePath(goal))) break;
        }
        used.insert(goal.image);
    }
}
} // namespace

std::vector<CustomGoal> addCustomGoals(CustomGoals& goals, std::vector<CustomGoal> added, const std::vector<cv::Mat>& images) {
    if (images.size() != added.size()) throw Error("addCustomGoals: " + std::to_string(added.size()) + " goals but " + std::to_string(images.size()) + " images");
    std::set<std::string> batchNames;
    for (size_t i = 0; i < added.size(); ++i) {
        checkNewGoal(goals, batchNames, added[i], images[i]);
        batchNames.insert(added[i].name);
    }
    if (goals.path.empty()) throw Error("the goals file has no path");
    fs::create_directories(fs::path(goals.path).parent_path());
    nameImages(goals, added);
    const std::string created = utcTimestamp();
    std::vector<std::string> written;
    try {
        for (size_t i = 0; i < added.size(); ++i) {
            if (added[i].created.empty()) added[i].created = created;
            std::vector<unsigned char> png;
            if (!cv::imencode(".png", images[i], png)) throw Error(goals.imagePath(added[i]) + ": cannot encode the goal image");
            writeFileAtomic(goals.imagePath(added[i]), png);
            written.push_back(goals.imagePath(added[i]));
        }
        CustomGoals next = goals;
        next.goals.insert(next.goals.end(), added.begin(), added.end());
        writeFileAtomic(goals.path, customGoalsToJson(next).dump(2) + "\n");
        goals = std::move(next);
    } catch (...) {
        std::error_code ec;
        for (const auto& f : written) fs::remove(f, ec);
        throw;
    }
    return added;
}

cv::Mat readGoalImage(const std::string& path) {
    if (!fs::exists(path)) throw Error(path + ": no such file");
    cv::Mat img;
    try {
        img = cv::imread(path, cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception&) {
        img.release();
    }
    if (img.empty()) throw Error(path + ": cannot be read as an image (PNG, JPEG, BMP, TIFF, ...)");
    if (std::min(img.cols, img.rows) < kMinGoalImagePx)
        throw Error(path + ": too small for a goal image (" + std::to_string(img.cols) + " x " + std::to_string(img.rows) +
                    " pixels; at least " + std::to_string(kMinGoalImagePx) + " on each side)");
    cv::Scalar mean, stddev;
    cv::meanStdDev(img, mean, stddev);
    if (stddev[0] < kMinGoalImageStdGrey) throw Error(path + ": the image is blank (one grey level), not a view");
    return img;
}

cv::Mat goalObservation(const cv::Mat& image, int side) {
    const int s = std::min(image.cols, image.rows);
    const cv::Mat square = image(cv::Rect((image.cols - s) / 2, (image.rows - s) / 2, s, s));
    cv::Mat out;
    cv::resize(square, out, {side, side}, 0, 0, cv::INTER_AREA);
    return out;
}

} // namespace teesim::curriculum
