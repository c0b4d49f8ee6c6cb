#include "video/navigation_video.h"

#include "anatomy/tissue_table.h"
#include "common/atomic_file.h"
#include "common/error.h"
#include "usim/image_io.h"
#include "usim/simulator.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <opencv2/videoio/registry.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>

namespace teesim::video {

namespace {

namespace L = anatomy::labels;
// The structures drawn, as in the trainer's 3D view (lungs, spine and soft tissue would hide the heart).
constexpr uint8_t kDrawn[] = {L::kAtriumLeft, L::kAtriumRight, L::kVentricleLeft, L::kVentricleRight, L::kAtrialAppendageLeft,
                              L::kAorta,      L::kPulmonaryArtery, L::kSuperiorVenaCava, L::kInferiorVenaCava, L::kValveMitral,
                              L::kValveTricuspid, L::kValveAortic, L::kEsophagus};
const cv::Scalar kBackgroundBgr(33, 26, 23);
const cv::Scalar kLiveBgr(255, 216, 140);
const cv::Scalar kGoalBgr(77, 230, 26);

cv::Mat toBgr(const cv::Mat& grey) {
    cv::Mat bgr;
    cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
    return bgr;
}

} // namespace

AnatomySketch::AnatomySketch(const env::PatientContext& ctx, int sizePx) : m_ctx(ctx), m_size(sizePx) {
    // Seen from the patient's left front (RAS: from -x, +y), superior up.
    const Vec3 towardsViewer = Vec3(-0.75, 0.66, 0).normalized();
    m_up = Vec3(0, 0, 1);
    m_right = m_up.cross(towardsViewer).normalized();
    std::vector<const anatomy::TriangleMesh*> meshes;
    Vec3 lo = Vec3::Constant(1e9), hi = Vec3::Constant(-1e9);
    for (const auto& m : ctx.patient->meshes()) {
        if (std::find(std::begin(kDrawn), std::end(kDrawn), m.label) == std::end(kDrawn)) continue;
        meshes.push_back(&m);
        const bool chamber = m.label == L::kAtriumLeft || m.label == L::kAtriumRight || m.label == L::kVentricleLeft || m.label == L::kVentricleRight;
        if (!chamber) continue;  // the chambers set the framing
        for (const auto& v : m.verticesMm) lo = lo.cwiseMin(v.cast<double>()), hi = hi.cwiseMax(v.cast<double>());
    }
    m_centre = meshes.empty() ? Vec3::Zero() : Vec3(0.5 * (lo + hi));
    const double extent = meshes.empty() ? 100.0 : (hi - lo).norm();
    m_pxPerMm = 0.7 * sizePx / std::max(extent, 1.0);
    struct Tri {
        double depth;
        std::array<cv::Point, 3> p;
        cv::Scalar colour;
    };
    std::vector<Tri> tris;
    const auto& table = anatomy::TissueTable::defaultTable();
    for (const auto* m : meshes) {
        const auto& c = table[m->label].colour;
        for (const auto& t : m->triangles) {
            const Vec3 a = m->verticesMm[size_t(t[0])].cast<double>(), b = m->verticesMm[size_t(t[1])].cast<double>(),
                       d = m->verticesMm[size_t(t[2])].cast<double>();
            const Vec3 n = (b - a).cross(d - a);
            if (n.norm() < 1e-9) continue;
            const double shade = 0.35 + 0.65 * std::abs(n.normalized().dot(towardsViewer));
            Tri tri;
            tri.depth = ((a + b + d) / 3.0).dot(towardsViewer);
            for (int k = 0; k < 3; ++k) {
                const cv::Point2f q = project(k == 0 ? a : k == 1 ? b : d);
                tri.p[size_t(k)] = cv::Point(int(std::lround(q.x * 16)), int(std::lround(q.y * 16)));
            }
            tri.colour = cv::Scalar(c[2] * shade, c[1] * shade, c[0] * shade);
            tris.push_back(tri);
        }
    }
    std::sort(tris.begin(), tris.end(), [](const Tri& x, const Tri& y) { return x.depth < y.depth; });  // far first
    m_anatomy = cv::Mat(sizePx, sizePx, CV_8UC3, kBackgroundBgr);
    for (const auto& t : tris) cv::fillConvexPoly(m_anatomy, t.p.data(), 3, t.colour, cv::LINE_AA, 4);
}

cv::Point2f AnatomySketch::project(const Vec3& p) const {
    const Vec3 d = p - m_centre;
    return {float(0.5 * m_size + d.dot(m_right) * m_pxPerMm), float(0.5 * m_size - d.dot(m_up) * m_pxPerMm)};
}

cv::Mat AnatomySketch::draw(const probe::ProbeState& live, const std::optional<probe::ProbeState>& goal) const {
    cv::Mat out = m_anatomy.clone();
    const auto& sector = m_ctx.simulator->config().sector;
    auto fan = [&](const probe::ProbeState& s, const cv::Scalar& colour) {
        const probe::ImagePlane plane = m_ctx.kinematics->forward(s).plane;
        std::vector<cv::Point> pts = {project(plane.originMm)};
        const double half = 0.5 * sector.sectorAngleDeg * M_PI / 180.0;
        for (int k = 0; k <= 16; ++k) {
            const double a = -half + 2 * half * k / 16.0;
            pts.push_back(project(plane.worldOf(sector.depthMm * std::sin(a), sector.depthMm * std::cos(a))));
        }
        cv::Mat layer = out.clone();
        cv::fillConvexPoly(layer, pts, colour, cv::LINE_AA);
        cv::addWeighted(layer, 0.35, out, 0.65, 0, out);
        cv::polylines(out, pts, true, colour, 1, cv::LINE_AA);
        cv::circle(out, pts[0], 4, colour, cv::FILLED, cv::LINE_AA);
    };
    if (goal) fan(*goal, kGoalBgr);
    fan(live, kLiveBgr);
    return out;
}

bool mp4Available() {
    for (const auto b : cv::videoio_registry::getWriterBackends())
        if (b == cv::CAP_FFMPEG) return true;
    return false;
}

VideoResult writeNavigationVideo(const std::string& path, const env::PatientContext& ctx, const env::PatientContext& goalCtx,
                                 const probe::ProbeState& goalImageState, const std::optional<probe::ProbeState>& goalPose,
                                 const std::vector<VideoFrame>& frames, double fps) {
    if (frames.empty()) throw Error(path + ": no frames to write");
    if (!(fps > 0 && fps <= 60)) throw Error(path + ": the frame rate must be in (0, 60]");
    const std::string ext = std::filesystem::path(path).extension().string();
    if (ext != ".mp4" && ext != ".png") throw Error(path + ": a video is written as .mp4 (or .png, an animated PNG)");
    const cv::Mat goalImage = toBgr(goalCtx.simulator->render(goalCtx.kinematics->forward(goalImageState).plane, kPanelPx, kPanelPx, 0).bmode);
    const AnatomySketch sketch(ctx, kPanelPx);
    std::vector<cv::Mat> images;
    for (const auto& f : frames) {
        cv::Mat frame(kCaptionPx + kPanelPx, 3 * kPanelPx, CV_8UC3, cv::Scalar(0, 0, 0));
        toBgr(ctx.simulator->render(ctx.kinematics->forward(f.state).plane, kPanelPx, kPanelPx, 0).bmode)
            .copyTo(frame(cv::Rect(0, kCaptionPx, kPanelPx, kPanelPx)));
        goalImage.copyTo(frame(cv::Rect(kPanelPx, kCaptionPx, kPanelPx, kPanelPx)));
        sketch.draw(f.state, goalPose).copyTo(frame(cv::Rect(2 * kPanelPx, kCaptionPx, kPanelPx, kPanelPx)));
        cv::putText(frame, f.caption, {6, 19}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(235, 235, 235), 1, cv::LINE_AA);
        for (int k = 0; k < 3; ++k)
            cv::putText(frame, k == 0 ? "live" : k == 1 ? "goal" : "3D", {k * kPanelPx + 6, kCaptionPx + 16}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                        k == 1 ? kGoalBgr : kLiveBgr, 1, cv::LINE_AA);
        images.push_back(frame);
    }
    VideoResult r;
    r.frames = int(images.size());
    if (ext == ".mp4" && mp4Available()) {
        const std::string tmp = atomicTempPath(path) + ".mp4";  // the muxer follows the extension
        cv::VideoWriter writer(tmp, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, images.front().size());
        if (writer.isOpened()) {
            for (const auto& im : images) writer.write(im);
            writer.release();
            commitAtomic(tmp, path);
            r.path = path;
            r.format = "mp4";
            return r;
        }
        std::error_code ec;
        std::filesystem::remove(tmp, ec);
    }
    r.path = ext == ".png" ? path : std::filesystem::path(path).replace_extension(".png").string();
    usim::writeAnimatedPngAtomic(r.path, images, int(std::lround(1000.0 / fps)));
    r.format = "apng";
    return r;
}

int apngFrameCount(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return -1;
    const std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)), {});
    try {
        return int(usim::decodeAnimatedPng(bytes).size());
    } catch (const Error&) {
        return -1;
    }
}

} // namespace teesim::video
