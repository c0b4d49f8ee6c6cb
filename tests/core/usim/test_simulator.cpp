// Tests of the ray-traced ultrasound simulator on a small hand-built patient: a 100 mm cube
// of soft tissue with a blood sphere (LV label) in front of the transducer and a lung slab
// off to the lateral side.

#include "usim/benchmark.h"
#include "usim/psf_filter.h"
#include "usim/simulator.h"

#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <QtTest/QtTest>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <array>
#include <functional>
#include <cmath>
#include <map>
#include <thread>
#include <vector>

using namespace teesim;
using namespace teesim::usim;
namespace lbl = teesim::anatomy::labels;

namespace {

const Vec3 kSphereCentre(50, 50, 70);
constexpr double kSphereRadius = 20.0;
const Vec3 kProbeOrigin(50, 50, 10);  // the sphere centre is 60 mm deep

// An icosphere with outward, counter-clockwise triangles.
anatomy::TriangleMesh icosphere(uint8_t label, const Vec3& centre, double radius, int subdivisions) {
    const double t = (1.0 + std::sqrt(5.0)) / 2.0;
    std::vector<Vec3> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                           {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
    for (auto& p : v) p.normalize();
    std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11},
                                      {1, 5, 9}, {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                      {3, 9, 4}, {3, 4, 2}, {3, 2, 6}, {3, 6, 8}, {3, 8, 9},
                                      {4, 9, 5}, {2, 4, 11}, {6, 2, 10}, {8, 6, 7}, {9, 8, 1}};
    for (int s = 0; s < subdivisions; ++s) {
        std::map<std::pair<int, int>, int> mid;
        auto midpoint = [&](int a, int b) {
            const auto key = std::minmax(a, b);
            if (auto it = mid.find(key); it != mid.end()) return it->second;
            v.push_back((v[a] + v[b]).normalized());
            return mid[key] = static_cast<int>(v.size()) - 1;
        };
        std::vector<Eigen::Vector3i> g;
        for (const auto& tri : f) {
            const int a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
            g.push_back({tri[0], a, c});
            g.push_back({tri[1], b, a});
            g.push_back({tri[2], c, b});
            g.push_back({a, b, c});
        }
        f = std::move(g);
    }
    anatomy::TriangleMesh m;
    m.label = label;
    for (const auto& p : v) m.verticesMm.push_back((centre + radius * p).cast<float>());
    m.triangles = f;
    return m;
}

// An axis-aligned box with outward faces.
anatomy::TriangleMesh box(uint8_t label, const Vec3& lo, const Vec3& hi) {
    anatomy::TriangleMesh m;
    m.label = label;
    for (int i = 0; i < 8; ++i)
        m.verticesMm.push_back(Vec3f(float(i & 1 ? hi.x() : lo.x()), float(i & 2 ? hi.y() : lo.y()),
                                     float(i & 4 ? hi.z() : lo.z())));
    const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& q : quads) {
        m.triangles.push_back({q[0], q[1], q[2]});
        m.triangles.push_back({q[0], q[2], q[3]});
    }
    return m;
}

struct PatientOptions {
    bool lung = true;
    std::function<int16_t(uint8_t label, const Vec3& p)> hu;  // the patient's CT (HU per voxel); none when empty
    int sphereCopies = 1;          // extra identical sphere meshes (shared-boundary duplicates)
    double copyRadiusOffsetMm = 0; // radius offset of the copies
};

anatomy::PatientPtr makePatient(const PatientOptions& o = {}) {
    anatomy::LabelVolume vol(Vec3i(100, 100, 100), Vec3(1, 1, 1), Vec3(0, 0, 0), lbl::kSoftTissue);
    for (int k = 0; k < 100; ++k)
        for (int j = 0; j < 100; ++j)
            for (int i = 0; i < 100; ++i) {
                if ((vol.worldOf(i, j, k) - kSphereCentre).norm() <= kSphereRadius) vol.at(i, j, k) = lbl::kVentricleLeft;
                if (o.lung && i >= 60 && k >= 25 && k <= 34) vol.at(i, j, k) = lbl::kLungLeft;
            }
    std::vector<anatomy::TriangleMesh> meshes;
    meshes.push_back(icosphere(lbl::kVentricleLeft, kSphereCentre, kSphereRadius, 4));
    for (int c = 1; c < o.sphereCopies; ++c)
        meshes.push_back(icosphere(lbl::kMyocardium, kSphereCentre, kSphereRadius + o.copyRadiusOffsetMm, 4));
    if (o.lung) meshes.push_back(box(lbl::kLungLeft, Vec3(59.5, -0.5, 24.5), Vec3(100.5, 100.5, 34.5)));
    anatomy::Centreline oesophagus({Vec3(50, 50, 0), Vec3(50, 50, 5), Vec3(50, 50, 10)}, 8.0);
    std::vector<int16_t> hu;
    if (o.hu) {
        hu.resize(vol.voxelCount());
        for (int k = 0; k < 100; ++k)
            for (int j = 0; j < 100; ++j)
                for (int i = 0; i < 100; ++i) hu[vol.index(i, j, k)] = o.hu(vol.at(i, j, k), vol.worldOf(i, j, k));
    }
    return std::make_shared<const anatomy::Patient>("synthetic", std::move(vol), std::move(meshes),
                                                    std::move(oesophagus), anatomy::Landmarks{}, std::move(hu));
}

// Lateral +x, axial +z (towards the sphere), elevation = lateral x axial = -y.
probe::ImagePlane basePlane() {
    probe::ImagePlane p;
    p.originMm = kProbeOrigin;
    p.rotation.col(0) = Vec3(1, 0, 0);
    p.rotation.col(1) = Vec3(0, 0, 1);
    p.rotation.col(2) = Vec3(0, -1, 0);
    return p;
}

// Mean of the pixels whose in-plane point (x, depth) satisfies `pred`.
template <typename Pred>
double meanWhere(const cv::Mat& img, const SectorLayout& L, Pred pred, int* count = nullptr) {
    double sum = 0;
    int n = 0;
    for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x) {
            double xm, dm;
            L.pixelToPlane(x, y, xm, dm);
            if (!pred(xm, dm)) continue;
            sum += img.at<uint8_t>(y, x);
            ++n;
        }
    if (count) *count = n;
    return n ? sum / n : 0.0;
}

double polarAngleDeg(double xm, double dm) { return radToDeg(std::atan2(xm, dm)); }

double correlation(const cv::Mat& a, const cv::Mat& b) {
    cv::Mat fa, fb;
    a.convertTo(fa, CV_64F);
    b.convertTo(fb, CV_64F);
    const cv::Scalar ma = cv::mean(fa), mb = cv::mean(fb);
    fa -= ma;
    fb -= mb;
    return fa.dot(fb) / std::sqrt(fa.dot(fa) * fb.dot(fb) + 1e-12);
}

bool sameBytes(const cv::Mat& a, const cv::Mat& b) {
    return a.size() == b.size() && a.type() == b.type() && cv::countNonZero(a != b) == 0;
}

} // namespace

class TestSimulator : public QObject {
    Q_OBJECT

private:
    anatomy::PatientPtr m_patient;
    std::unique_ptr<Simulator> m_sim;

private Q_SLOTS:
    void initTestCase() {
        m_patient = makePatient();
        m_sim = std::make_unique<Simulator>(m_patient);
    }

    void sizesAndTypes() {
        const SectorConfig& sc = m_sim->config().sector;
        const std::vector<std::pair<int, int>> sizes = {{64, 64}, {128, 96}, {200, 512}, {512, 512}, {512, 64}};
        for (const auto& [w, h] : sizes) {
            const UltrasoundImage img = m_sim->render(basePlane(), w, h, 1);
            QCOMPARE(img.bmode.type(), CV_8UC1);
            QCOMPARE(img.labels.type(), CV_8UC1);
            QCOMPARE(img.bmode.cols, w);
            QCOMPARE(img.bmode.rows, h);
            QCOMPARE(img.labels.cols, w);
            QCOMPARE(img.labels.rows, h);
            const SectorLayout L = SectorLayout::make(sc, w, h);
            int outsideNonZero = 0, inside = 0, insideBright = 0;
            for (int y = 0; y < h; ++y)
                for (int x = 0; x < w; ++x) {
                    if (L.insideSector(sc, x, y)) {
                        ++inside;
                        insideBright += img.bmode.at<uint8_t>(y, x) > 20;
                    } else {
                        outsideNonZero += img.bmode.at<uint8_t>(y, x) != 0;
                        outsideNonZero += img.labels.at<uint8_t>(y, x) != 0;
                    }
                }
            QCOMPARE(outsideNonZero, 0);
            // The sector fills a good part of the image and shows echoes.
            const double sectorAreaPx = degToRad(sc.sectorAngleDeg) / 2 * sc.depthMm * sc.depthMm / (L.mmPerPixel * L.mmPerPixel);
            QVERIFY2(std::abs(inside - sectorAreaPx) < 0.03 * sectorAreaPx + 2 * (w + h),
                     qPrintable(QString("inside %1, sector area %2 px").arg(inside).arg(sectorAreaPx)));
            QVERIFY(insideBright > inside / 5);
            // The whole sector fits: its extreme points are inside the image.
            double xm, dm;
            L.pixelToPlane(w - 1, h - 1, xm, dm);
            QVERIFY(dm >= sc.depthMm - 1e-9);
            QVERIFY(xm >= sc.depthMm * std::sin(degToRad(sc.sectorAngleDeg / 2)) - 1e-9);
        }
    }

    void labelImage() {
        const int w = 256, h = 256;
        const cv::Mat labels = m_sim->renderLabels(basePlane(), w, h);
        const UltrasoundImage img = m_sim->render(basePlane(), w, h, 3);
        QVERIFY(sameBytes(labels, img.labels));
        const SectorConfig& sc = m_sim->config().sector;
        const SectorLayout L = SectorLayout::make(sc, w, h);
        const probe::ImagePlane plane = basePlane();
        int mismatches = 0, sphere = 0, inside = 0;
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x) {
                if (!L.insideSector(sc, x, y)) continue;
                ++inside;
                double xm, dm;
                L.pixelToPlane(x, y, xm, dm);
                const uint8_t truth = m_patient->labels().atWorld(plane.worldOf(xm, dm));
                mismatches += labels.at<uint8_t>(y, x) != truth;
                sphere += labels.at<uint8_t>(y, x) == lbl::kVentricleLeft;
            }
        QVERIFY2(mismatches <= inside / 1000, qPrintable(QString("%1 mismatches").arg(mismatches)));
        // The sphere's section in the plane is a disc of radius 20 mm.
        const double expected = kPi * kSphereRadius * kSphereRadius / (L.mmPerPixel * L.mmPerPixel);
        QVERIFY2(std::abs(sphere - expected) < 0.05 * expected,
                 qPrintable(QString("sphere pixels %1, expected %2").arg(sphere).arg(expected)));
        auto labelAt = [&](double xm, double dm) {
            const int px = static_cast<int>(std::lround(L.apexXPx + xm / L.mmPerPixel));
            const int py = static_cast<int>(std::lround(L.apexYPx + dm / L.mmPerPixel));
            return labels.at<uint8_t>(py, px);
        };
        QCOMPARE(int(labelAt(0, 60)), int(lbl::kVentricleLeft));
        QCOMPARE(int(labelAt(-30, 40)), int(lbl::kSoftTissue));
        QCOMPARE(int(labelAt(20, 20)), int(lbl::kLungLeft));
        QCOMPARE(int(labelAt(0, 120)), 0);  // beyond the volume
    }

    void bloodIsDark() {
        const int w = 256, h = 256;
        const UltrasoundImage img = m_sim->render(basePlane(), w, h, 5);
        const SectorLayout L = SectorLayout::make(m_sim->config().sector, w, h);
        int nb = 0, nt = 0;
        const double blood = meanWhere(img.bmode, L, [](double x, double d) { return std::hypot(x, d - 60) < 14; }, &nb);
        const double tissue = meanWhere(img.bmode, L, [](double x, double d) {
            return x > -40 && x < -26 && d > 50 && d < 70;
        }, &nt);
        QVERIFY(nb > 100 && nt > 100);
        QVERIFY2(blood < 0.35 * tissue, qPrintable(QString("blood %1 tissue %2").arg(blood).arg(tissue)));
        QVERIFY2(tissue > 60, qPrintable(QString("tissue %1").arg(tissue)));
    }

    void sphereWallEcho() {
        const int w = 256, h = 256;
        const UltrasoundImage img = m_sim->render(basePlane(), w, h, 7);
        const SectorLayout L = SectorLayout::make(m_sim->config().sector, w, h);
        // Per column near the centre, the brightest pixel around the front wall (40 mm deep)
        // against the speckle just in front of it.
        double wallSum = 0, tissueSum = 0;
        int columns = 0;
        for (int x = 0; x < w; ++x) {
            double xm, dm;
            L.pixelToPlane(x, 0, xm, dm);
            if (std::abs(xm) > 6) continue;
            int wallMax = 0;
            double tissue = 0;
            int nt = 0;
            for (int y = 0; y < h; ++y) {
                L.pixelToPlane(x, y, xm, dm);
                const int v = img.bmode.at<uint8_t>(y, x);
                if (dm > 37.5 && dm < 42.5) wallMax = std::max(wallMax, v);
                if (dm > 22 && dm < 34) {
                    tissue += v;
                    ++nt;
                }
            }
            wallSum += wallMax;
            tissueSum += tissue / nt;
            ++columns;
        }
        const double wall = wallSum / columns, tissue = tissueSum / columns;
        QVERIFY2(wall > tissue + 40 && wall > 180,
                 qPrintable(QString("front wall %1, tissue %2").arg(wall).arg(tissue)));

        // Without interface echoes the wall is no brighter than the speckle around it.
        SimulatorConfig cfg;
        cfg.echo.interfaceStrength = 0.0;
        const Simulator noInterfaces(m_patient, cfg);
        const UltrasoundImage flat = noInterfaces.render(basePlane(), w, h, 7);
        auto wallBand = [&](double x, double d) { return std::abs(x) < 6 && std::abs(std::hypot(x, d - 60) - 20) < 1.0; };
        const double withIf = meanWhere(img.bmode, L, wallBand);
        const double withoutIf = meanWhere(flat.bmode, L, wallBand);
        QVERIFY2(withIf > withoutIf + 40, qPrintable(QString("wall band %1 vs %2").arg(withIf).arg(withoutIf)));
    }

    void lungShadow() {
        const int w = 256, h = 256;
        const UltrasoundImage img = m_sim->render(basePlane(), w, h, 9);
        const SectorLayout L = SectorLayout::make(m_sim->config().sector, w, h);
        auto region = [](double lo, double hi) {
            return [lo, hi](double x, double d) {
                const double a = polarAngleDeg(x, d), r = std::hypot(x, d);
                return a > lo && a < hi && r > 45 && r < 85;
            };
        };
        const double shadow = meanWhere(img.bmode, L, region(28, 42));
        const double mirror = meanWhere(img.bmode, L, region(-42, -28));
        QVERIFY2(shadow < 12, qPrintable(QString("behind the lung: %1").arg(shadow)));
        QVERIFY2(mirror > 60, qPrintable(QString("mirror region: %1").arg(mirror)));
        // The lung surface itself is a bright, near-total reflection: along each line that
        // meets its front face, the brightest pixel near the face is (nearly) white.
        int lines = 0, whiteLines = 0;
        for (double a = 35; a <= 43; a += 1.0) {
            int best = 0;
            for (double d = 12.5; d < 17.5; d += 0.25) {
                const double x = d * std::tan(degToRad(a));
                const int px = static_cast<int>(std::lround(L.apexXPx + x / L.mmPerPixel));
                const int py = static_cast<int>(std::lround(L.apexYPx + d / L.mmPerPixel));
                best = std::max(best, int(img.bmode.at<uint8_t>(py, px)));
            }
            ++lines;
            whiteLines += best >= 230;
        }
        QVERIFY2(whiteLines == lines, qPrintable(QString("%1 of %2 lines show the lung surface").arg(whiteLines).arg(lines)));
    }

    void pointSpreadFiltersEqualOpenCvs() {
        // The polar image's PSF filters give OpenCV's separable filter (BORDER_REPLICATE), which
        // the echo model used before, within float rounding: along rows and across rows on a
        // column band, for kernels from 3 taps to longer than the image.
        cv::RNG rng(5);
        const cv::Mat one(1, 1, CV_32F, cv::Scalar(1.0f));
        for (int taps : {3, 5, 7, 13, 21}) {
            const cv::Mat k = cv::getGaussianKernel(taps, 0.3 * taps, CV_32F);
            const HalfKernel h = halfKernelOf(k);
            QCOMPARE(int(h.size()), taps / 2 + 1);
            for (const cv::Size size : {cv::Size(90, 36), cv::Size(7, 5)}) {
                cv::Mat img(size, CV_32FC1);
                rng.fill(img, cv::RNG::NORMAL, 0.0, 3.0);
                std::vector<float> scratch;
                cv::Mat ours = img.clone(), ref;
                filterRows(ours, h, scratch);
                cv::sepFilter2D(img, ref, CV_32F, k, one, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
                QVERIFY2(cv::norm(ours, ref, cv::NORM_INF) < 1e-5, qPrintable(QString("rows, %1 taps").arg(taps)));
                QVERIFY(cv::norm(ours, img, cv::NORM_INF) > 0.1);  // it filtered
                const int j0 = size.width / 3, j1 = size.width - 1;
                ours = img.clone();
                ref = img.clone();
                filterColumns(ours, j0, j1, h, scratch);
                cv::Mat band = ref.colRange(j0, j1);
                cv::sepFilter2D(band, band, CV_32F, one, k, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
                QVERIFY2(cv::norm(ours, ref, cv::NORM_INF) < 1e-5, qPrintable(QString("columns, %1 taps").arg(taps)));
                QCOMPARE(cv::norm(ours.colRange(0, j0), img.colRange(0, j0), cv::NORM_INF), 0.0);  // outside the band: untouched
            }
        }
        // Not a symmetric odd kernel: refused.
        QVERIFY_THROWS_EXCEPTION(Error, halfKernelOf(cv::Mat(4, 1, CV_32F, cv::Scalar(0.25f))));
        cv::Mat skew = cv::getGaussianKernel(5, 1.0, CV_32F);
        skew.at<float>(0) += 0.01f;
        QVERIFY_THROWS_EXCEPTION(Error, halfKernelOf(skew));
    }

    void bmodeAloneEqualsTheFullRender() {
        // Observations render the B-mode image without the label image: the same bytes.
        const probe::ImagePlane plane = basePlane();
        for (int side : {64, 128}) {
            const UltrasoundImage full = m_sim->render(plane, side, side, 9);
            QVERIFY(sameBytes(m_sim->renderBmode(plane, side, side, 9), full.bmode));
        }
    }

    void deterministic() {
        const probe::ImagePlane plane = basePlane();
        const UltrasoundImage a = m_sim->render(plane, 200, 160, 42);
        const UltrasoundImage b = m_sim->render(plane, 200, 160, 42);
        QVERIFY(sameBytes(a.bmode, b.bmode));
        QVERIFY(sameBytes(a.labels, b.labels));
        // A second simulator of the same patient gives the same bytes.
        const Simulator other(m_patient);
        QVERIFY(sameBytes(a.bmode, other.render(plane, 200, 160, 42).bmode));
        // Another seed changes only the electronic noise.
        const UltrasoundImage c = m_sim->render(plane, 200, 160, 43);
        QVERIFY(!sameBytes(a.bmode, c.bmode));
        QVERIFY2(correlation(a.bmode, c.bmode) > 0.9,
                 qPrintable(QString("seed change correlation %1").arg(correlation(a.bmode, c.bmode))));
    }

    void speckleAnchoredInPatient() {
        const int w = 512, h = 512;
        const SectorLayout L = SectorLayout::make(m_sim->config().sector, w, h);
        const int shiftPx = 3;
        probe::ImagePlane a = basePlane();
        probe::ImagePlane b = a;
        b.originMm += shiftPx * L.mmPerPixel * a.lateral();  // about 1.2 mm
        const cv::Mat ia = m_sim->render(a, w, h, 11).bmode;
        const cv::Mat ib = m_sim->render(b, w, h, 11).bmode;
        // A tissue patch in front of the sphere: 12 mm left to 4 mm right, 18..34 mm deep.
        const int x0 = static_cast<int>(L.apexXPx - 12 / L.mmPerPixel), x1 = static_cast<int>(L.apexXPx + 4 / L.mmPerPixel);
        const int y0 = static_cast<int>(L.apexYPx + 18 / L.mmPerPixel), y1 = static_cast<int>(L.apexYPx + 34 / L.mmPerPixel);
        const cv::Rect ra(x0, y0, x1 - x0, y1 - y0);
        const cv::Rect rb = ra - cv::Point(shiftPx, 0);  // the same world points in image b
        const double anchored = correlation(ia(ra), ib(rb));
        const double probeFixed = correlation(ia(ra), ib(ra));
        qInfo("speckle correlation: same world points %.3f, same pixels %.3f", anchored, probeFixed);
        QVERIFY2(anchored > 0.7, qPrintable(QString("anchored %1").arg(anchored)));
        QVERIFY2(anchored > probeFixed + 0.3, qPrintable(QString("anchored %1, probe-fixed %2").arg(anchored).arg(probeFixed)));
    }

    void duplicateSurfacesMerge() {
        // A second mesh at the very same place (a neighbour's shared boundary) adds nothing.
        PatientOptions o;
        o.sphereCopies = 2;
        const Simulator twice(makePatient(o));
        const UltrasoundImage one = m_sim->render(basePlane(), 160, 160, 2);
        const UltrasoundImage two = twice.render(basePlane(), 160, 160, 2);
        QVERIFY(sameBytes(one.bmode, two.bmode));
        // ... and one 0.3 mm off is merged too: the image barely changes.
        o.copyRadiusOffsetMm = 0.3;
        const Simulator near(makePatient(o));
        const cv::Mat close = near.render(basePlane(), 160, 160, 2).bmode;
        cv::Mat diff;
        cv::absdiff(one.bmode, close, diff);
        QVERIFY2(cv::mean(diff)[0] < 2.0, qPrintable(QString("mean diff %1").arg(cv::mean(diff)[0])));
        QCOMPARE(twice.patient().triangleCount(), 2 * m_patient->meshes()[0].triangles.size() +
                                                      m_patient->meshes()[1].triangles.size());
    }

    void threadSafe() {
        struct Job {
            probe::ImagePlane plane;
            int w, h;
            uint64_t seed;
        };
        std::vector<Job> jobs;
        for (int i = 0; i < 6; ++i) {
            probe::ImagePlane p = basePlane();
            p.originMm += Vec3(0.7 * i, 0.3 * i, 0);
            p.rotation = rotationAboutDeg(Vec3(0, 0, 1), 7.0 * i) * p.rotation;
            jobs.push_back({p, 96 + 40 * i, 256 - 20 * i, static_cast<uint64_t>(100 + i)});
        }
        // A fresh simulator: the remap caches are filled concurrently too.
        const Simulator sim(m_patient);
        constexpr int kThreads = 8;
        std::vector<std::vector<UltrasoundImage>> results(kThreads);
        std::vector<std::thread> threads;
        for (int t = 0; t < kThreads; ++t)
            threads.emplace_back([&, t] {
                for (size_t j = 0; j < jobs.size(); ++j) {
                    const Job& job = jobs[(j + t) % jobs.size()];
                    results[t].push_back(sim.render(job.plane, job.w, job.h, job.seed));
                }
            });
        for (auto& th : threads) th.join();
        for (int t = 0; t < kThreads; ++t)
            for (size_t j = 0; j < jobs.size(); ++j) {
                const Job& job = jobs[(j + t) % jobs.size()];
                const UltrasoundImage ref = m_sim->render(job.plane, job.w, job.h, job.seed);
                QVERIFY(sameBytes(results[t][j].bmode, ref.bmode));
                QVERIFY(sameBytes(results[t][j].labels, ref.labels));
            }
    }

    void rejectsBadSizes() {
        const probe::ImagePlane p = basePlane();
        QVERIFY_THROWS_EXCEPTION(teesim::Error, m_sim->render(p, 63, 128));
        QVERIFY_THROWS_EXCEPTION(teesim::Error, m_sim->render(p, 128, 63));
        QVERIFY_THROWS_EXCEPTION(teesim::Error, m_sim->render(p, 513, 128));
        QVERIFY_THROWS_EXCEPTION(teesim::Error, m_sim->render(p, 128, 513));
        QVERIFY_THROWS_EXCEPTION(teesim::Error, m_sim->renderLabels(p, 63, 64));
        QVERIFY_THROWS_EXCEPTION(teesim::Error, m_sim->renderLabels(p, 64, 513));
        // Edge sizes are fine.
        QCOMPARE(m_sim->render(p, 64, 512).bmode.rows, 512);
        QCOMPARE(m_sim->render(p, 512, 64).bmode.cols, 512);
    }

    void simulatorConfigIsRecordedAndRead() {
        // Run configs and model files record the simulator; what they recorded comes back.
        SimulatorConfig c;
        c.sector.depthMm = 120;
        c.echo.gainDb = 3;
        const SimulatorConfig back = SimulatorConfig::fromJson(c.toJson(), "test");
        QCOMPARE(back.toJson(), c.toJson());
        QCOMPARE(back.sector.polarGrid, std::string("matched"));
        // A record from before the polar grid was a setting: the fixed 128-line grid.
        Json old = c.toJson();
        old["sector"].erase("polar_grid");
        QCOMPARE(SimulatorConfig::fromJson(old, "test").sector.polarGrid, std::string("fixed128"));
        QCOMPARE(SimulatorConfig::fromJson(Json::object(), "test").toJson(), SimulatorConfig::legacy().toJson());
        Json bad = c.toJson();
        bad["sector"]["polar_grid"] = "fine";
        QVERIFY_THROWS_EXCEPTION(Error, SimulatorConfig::fromJson(bad, "model.teemodel"));
        try {
            SimulatorConfig::fromJson(bad, "model.teemodel");
        } catch (const Error& e) {
            QVERIFY(std::string(e.what()).find("model.teemodel") != std::string::npos);
            QVERIFY(std::string(e.what()).find("polar_grid") != std::string::npos);  // the JSON key
        }
        // The two grids render the same plane differently at 64x64 (35 vs 128 scan lines)
        // and identically in the label image.
        const Simulator legacy(m_patient, SimulatorConfig::legacy());
        const auto matched64 = m_sim->polarGrid(64, 64), fixed64 = legacy.polarGrid(64, 64);
        // Matched: half a line per output pixel of arc at full depth, two samples per pixel of
        // depth (35 x 89 for the default 90 degree, 140 mm sector).
        const SectorConfig& sc = m_sim->config().sector;
        const double depthPx = sc.depthMm / SectorLayout::make(sc, 64, 64).mmPerPixel;
        QCOMPARE(matched64.lines, int(std::lround(0.5 * degToRad(sc.sectorAngleDeg) * depthPx)));
        QCOMPARE(matched64.samples, int(std::lround(2.0 * depthPx)));
        QCOMPARE(fixed64.lines, 128);
        QCOMPARE(fixed64.samples, 128);
        QCOMPARE(matched64.subRays, m_sim->config().echo.subRays);
        // Larger outputs get more lines, up to the configured maximum.
        QVERIFY(m_sim->polarGrid(128, 128).lines > matched64.lines);
        QCOMPARE(m_sim->polarGrid(512, 512).lines, m_sim->config().sector.scanLines);
        QVERIFY_THROWS_EXCEPTION(Error, m_sim->polarGrid(32, 64));
        const auto a = m_sim->render(basePlane(), 64, 64, 1), b = legacy.render(basePlane(), 64, 64, 1);
        QVERIFY(cv::norm(a.bmode, b.bmode, cv::NORM_L1) > 0);
        QCOMPARE(cv::norm(a.labels, b.labels, cv::NORM_L1), 0.0);
    }

    void rejectsBadConfigs() {
        SimulatorConfig cfg;
        cfg.sector.scanLines = 100;
        QVERIFY_THROWS_EXCEPTION(teesim::Error, Simulator(m_patient, cfg));
        cfg = {};
        cfg.echo.dynamicRangeDb = 0;
        QVERIFY_THROWS_EXCEPTION(teesim::Error, Simulator(m_patient, cfg));
        cfg = {};
        cfg.echo.subRays = 0;
        QVERIFY_THROWS_EXCEPTION(teesim::Error, cfg.validate());
        cfg = {};
        cfg.sector.sectorAngleDeg = 200;
        QVERIFY_THROWS_EXCEPTION(teesim::Error, cfg.validate());
        // A mesh with an index outside its vertices is bad input.
        auto bad = std::make_shared<const anatomy::Patient>(
            "bad", m_patient->labels(),
            std::vector<anatomy::TriangleMesh>{[] {
                anatomy::TriangleMesh m = box(lbl::kLungLeft, Vec3(0, 0, 0), Vec3(1, 1, 1));
                m.triangles[0][1] = 99;
                return m;
            }()},
            m_patient->oesophagus(), anatomy::Landmarks{});
        QVERIFY_THROWS_EXCEPTION(teesim::Error, Simulator{bad});
    }

    void benchmarkRuns() {
        // The bench renders each size for at least its budget and reports what it timed: the
        // rates are its render counts over its measured times (no assertion on the speed).
        const double budget = 0.05;
        const SimBenchFigures f = benchmarkSimulator(*m_sim, {basePlane()}, budget);
        QVERIFY(f.renders128 >= 1 && f.renders512 >= 1);
        QVERIFY2(f.seconds128 >= budget && f.seconds512 >= budget && std::isfinite(f.seconds128) && std::isfinite(f.seconds512),
                 qPrintable(QString("timed %1 s and %2 s for a budget of %3 s").arg(f.seconds128).arg(f.seconds512).arg(budget)));
        QCOMPARE(f.imagesPerSec128, double(f.renders128) / f.seconds128);
        QCOMPARE(f.framesPerSec512, double(f.renders512) / f.seconds512);
        QCOMPARE(f.msPer128, 1000.0 * f.seconds128 / double(f.renders128));
        QCOMPARE(f.msPer512, 1000.0 * f.seconds512 / double(f.renders512));
        QCOMPARE(f.triangles, static_cast<int>(m_patient->triangleCount()));
        QVERIFY_THROWS_EXCEPTION(teesim::Error, benchmarkSimulator(*m_sim, {}, 0.05));
        QVERIFY_THROWS_EXCEPTION(teesim::Error, benchmarkSimulator(*m_sim, {basePlane()}, 0.0));
        QVERIFY_THROWS_EXCEPTION(teesim::Error, benchmarkSimulator(*m_sim, {basePlane()}, std::nan("")));
    }

    void ctIntensitiesModulateTheEcho() {
        // In the CT's frame: the probe looks along +z; depth = z - 10 mm on the central line.
        const auto& table = anatomy::TissueTable::defaultTable();
        auto typical = [&](uint8_t l, const Vec3&) { return int16_t(table[l].typicalHu); };
        const SectorConfig& sc = m_sim->config().sector;
        const int w = 256, h = 256;
        const SectorLayout L = SectorLayout::make(sc, w, h);
        auto render = [&](const PatientOptions& o) { return Simulator(makePatient(o)).render(basePlane(), w, h, 3).bmode; };
        PatientOptions plain;
        plain.lung = false;
        const cv::Mat base = render(plain);

        // A CT at each tissue's typical HU changes nothing, except in the voxels a boundary
        // cuts (the mesh and the voxel grid draw it a fraction of a voxel apart).
        auto nearlySame = [&](const cv::Mat& a) {
            cv::Mat diff;
            cv::absdiff(a, base, diff);
            return correlation(a, base) > 0.999 && cv::mean(diff)[0] < 0.1;
        };
        PatientOptions flat = plain;
        flat.hu = typical;
        QVERIFY(nearlySame(render(flat)));

        // Contrast-filled blood (350 HU) echoes as blood does: iodine does not scatter ultrasound.
        PatientOptions contrast = plain;
        contrast.hu = [&](uint8_t l, const Vec3& p) { return l == lbl::kVentricleLeft ? int16_t(350) : typical(l, p); };
        QVERIFY(nearlySame(render(contrast)));

        // A calcified plate in the tissue 15-19 mm deep is bright and shadows what lies behind it.
        PatientOptions calcium = plain;
        calcium.hu = [&](uint8_t l, const Vec3& p) {
            return std::abs(p.x() - 50) < 12 && p.z() >= 25 && p.z() < 29 ? int16_t(1000) : typical(l, p);
        };
        const cv::Mat calc = render(calcium);
        auto plate = [](double x, double d) { return std::abs(x) < 6 && d >= 14.0 && d < 17.0; };  // its front, blurred by the pulse
        auto behind = [](double x, double d) { return std::abs(x) < 4 && d >= 85 && d < 100; };
        const double plateBase = meanWhere(base, L, plate), plateCalc = meanWhere(calc, L, plate);
        const double behindBase = meanWhere(base, L, behind), behindCalc = meanWhere(calc, L, behind);
        QVERIFY2(plateCalc > plateBase + 20, qPrintable(QString("calcified plate %1 vs tissue %2").arg(plateCalc).arg(plateBase)));
        QVERIFY2(behindCalc < 0.5 * behindBase, qPrintable(QString("behind the plate %1 vs %2 without it").arg(behindCalc).arg(behindBase)));

        // Denser tissue (typical + 150 HU) scatters more: it is brighter; the blood is not.
        PatientOptions dense = plain;
        dense.hu = [&](uint8_t l, const Vec3& p) { return int16_t(typical(l, p) + (l == lbl::kSoftTissue ? 150 : 0)); };
        const cv::Mat d = render(dense);
        auto tissue = [](double x, double dd) { return std::abs(x) < 10 && dd >= 10 && dd < 25; };
        QVERIFY2(meanWhere(d, L, tissue) > meanWhere(base, L, tissue) + 5,
                 qPrintable(QString("%1 vs %2").arg(meanWhere(d, L, tissue)).arg(meanWhere(base, L, tissue))));
    }
};

QTEST_APPLESS_MAIN(TestSimulator)
#include "test_simulator.moc"
