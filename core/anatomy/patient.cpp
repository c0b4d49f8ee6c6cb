#include "anatomy/patient.h"

#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <vtkCellArray.h>
#include <vtkCellArrayIterator.h>
#include <vtkFlyingEdges3D.h>
#include <vtkFloatArray.h>
#include <vtkImageData.h>
#include <vtkImageGaussianSmooth.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkQuadricClustering.h>
#include <vtkSmartPointer.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>

namespace teesim::anatomy {

void MeshOptions::validate() const {
    if (!(smoothingSigmaVoxels >= 0.3 && smoothingSigmaVoxels <= 3))
        throw Error("MeshOptions: field 'smoothingSigmaVoxels' must be in [0.3, 3]");
    if (!(clusterSpacingMm >= 0 && clusterSpacingMm <= 10))
        throw Error("MeshOptions: field 'clusterSpacingMm' must be in [0, 10] (0 = no decimation)");
    if (keepBelowTriangles < 0) throw Error("MeshOptions: field 'keepBelowTriangles' must be >= 0");
}

const std::vector<uint8_t>& requiredStructures() {
    static const std::vector<uint8_t> required = {labels::kEsophagus, labels::kAtriumLeft, labels::kAtriumRight,
                                                  labels::kVentricleLeft, labels::kVentricleRight, labels::kAorta};
    return required;
}

Patient::Patient(std::string id, LabelVolume volume, std::vector<TriangleMesh> meshes, Centreline oesophagus,
                 Landmarks landmarks, std::vector<int16_t> huVoxels)
    : m_id(std::move(id)), m_volume(std::move(volume)), m_meshes(std::move(meshes)),
      m_oesophagus(std::move(oesophagus)), m_landmarks(landmarks), m_hu(std::move(huVoxels)) {
    TEE_CHECK_EQ(m_volume.voxels.size(), size_t(m_volume.dims.x()) * m_volume.dims.y() * m_volume.dims.z());
    TEE_CHECK(m_hu.empty() || m_hu.size() == m_volume.voxels.size());
    const auto hist = m_volume.histogram();
    for (int i = 0; i < 256; ++i) m_present[i] = hist[i] > 0;
}

size_t Patient::triangleCount() const {
    size_t n = 0;
    for (const auto& m : m_meshes) n += m.triangles.size();
    return n;
}

size_t Patient::memoryBytes() const {
    size_t bytes = m_volume.voxels.size() + m_hu.size() * sizeof(int16_t);
    for (const auto& m : m_meshes)
        bytes += m.verticesMm.size() * sizeof(Vec3f) + m.triangles.size() * sizeof(Eigen::Vector3i);
    return bytes;
}

std::shared_ptr<const Patient> Patient::fromLabelVolume(std::string id, LabelVolume volume,
                                                        std::optional<Landmarks> landmarks,
                                                        const MeshOptions& meshOptions,
                                                        std::vector<int16_t> huVoxels) {
    meshOptions.validate();
    if (volume.dims.minCoeff() < 8) throw Error(id + ": label map is too small (" + std::to_string(volume.dims.x()) + "x" +
                                                std::to_string(volume.dims.y()) + "x" + std::to_string(volume.dims.z()) + ")");
    const auto hist = volume.histogram();
    std::string missing;
    const double minMl = 1.0;
    for (uint8_t label : requiredStructures()) {
        if (hist[label] * volume.voxelVolumeMl() < minMl) {
            if (!missing.empty()) missing += ", ";
            missing += TissueTable::defaultTable()[label].name;
        }
    }
    if (!missing.empty()) throw Error(id + ": label map lacks required structure(s): " + missing);
    Centreline centreline = extractCentreline(volume);
    Landmarks lm = landmarks ? *landmarks : deriveLandmarks(volume);
    std::vector<TriangleMesh> meshes = extractMeshes(volume, meshOptions);
    return std::make_shared<const Patient>(std::move(id), std::move(volume), std::move(meshes), std::move(centreline), lm,
                                           std::move(huVoxels));
}

namespace {

constexpr double kTrackStepMm = 3.0;        // spacing of the probe path's samples while tracking
constexpr double kTrackSlabMm = 1.6;        // half-thickness of the cross-section gathered per step
constexpr double kTrackWindowMm = 18.0;     // radius of the cross-section gathered per step (the stomach around the probe is collapsed)
constexpr double kMaxProbePathMm = 450.0;

bool onProbePath(uint8_t l) { return l == labels::kEsophagus || l == labels::kStomach; }

// Centroid of the probe-path voxels in a thin disc around c, normal to d.
bool crossSectionCentroid(const LabelVolume& v, const Vec3& c, const Vec3& d, Vec3& centroid) {
    const Vec3 lo = ((c - Vec3::Constant(kTrackWindowMm) - v.originMm).array() / v.spacingMm.array()).floor();
    const Vec3 hi = ((c + Vec3::Constant(kTrackWindowMm) - v.originMm).array() / v.spacingMm.array()).ceil();
    Vec3 sum = Vec3::Zero();
    size_t n = 0;
    for (int k = std::max(0, int(lo.z())); k <= std::min(v.dims.z() - 1, int(hi.z())); ++k)
        for (int j = std::max(0, int(lo.y())); j <= std::min(v.dims.y() - 1, int(hi.y())); ++j)
            for (int i = std::max(0, int(lo.x())); i <= std::min(v.dims.x() - 1, int(hi.x())); ++i) {
                if (!onProbePath(v.at(i, j, k))) continue;
                const Vec3 q = v.worldOf(i, j, k) - c;
                const double along = q.dot(d);
                if (std::abs(along) > kTrackSlabMm || (q - along * d).squaredNorm() > kTrackWindowMm * kTrackWindowMm) continue;
                sum += q + c;
                ++n;
            }
    if (n < 4) return false;
    centroid = sum / double(n);
    return true;
}

} // namespace

Centreline extractCentreline(const LabelVolume& v) {
    // Lumen radius from the oesophagus's median axial cross-section; the top of the path at
    // its highest slice.
    std::vector<size_t> counts;
    Vec3 top = Vec3::Zero();
    for (int k = v.dims.z() - 1; k >= 0; --k) {
        Vec3 sum = Vec3::Zero();
        size_t n = 0;
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i)
                if (v.at(i, j, k) == labels::kEsophagus) {
                    sum += v.worldOf(i, j, k);
                    ++n;
                }
        if (n < 4) continue;
        if (counts.empty()) top = sum / double(n);
        counts.push_back(n);
    }
    if (counts.size() < 10)
        throw Error("label map: the oesophagus (esophagus) label spans too few slices for a centreline");
    std::nth_element(counts.begin(), counts.begin() + counts.size() / 2, counts.end());
    const double areaMm2 = counts[counts.size() / 2] * v.spacingMm.x() * v.spacingMm.y();
    const double outerRadius = std::sqrt(areaMm2 / kPi);
    const double lumenRadius = std::max(4.0, outerRadius - 3.0);

    // Track the lumen from the top: each step takes the centroid of the oesophagus and
    // stomach voxels in a cross-section a little ahead, so the path follows the oesophagus
    // down and bends with it through the hiatus into the stomach.
    std::vector<Vec3> track = {top};
    Vec3 dir(0, 0, -1);
    for (double length = 0; length < kMaxProbePathMm; length += kTrackStepMm) {
        Vec3 next;
        if (!crossSectionCentroid(v, track.back() + kTrackStepMm * dir, dir, next)) break;
        const Vec3 moved = next - track.back();
        if (moved.norm() < 0.5 || moved.dot(dir) <= 0) break;
        dir = (0.6 * dir + 0.4 * moved.normalized()).normalized();
        track.push_back(next);
    }
    if (track.size() < 10) throw Error("label map: the oesophagus (esophagus) label is too short for a probe path");

    // Moving-average smoothing, then resampling every 2 mm of arc length.
    std::vector<Vec3> smooth(track.size());
    const int halfWindow = 3;
    for (size_t i = 0; i < track.size(); ++i) {
        Vec3 sum = Vec3::Zero();
        int n = 0;
        for (int d = -halfWindow; d <= halfWindow; ++d) {
            const long j = long(i) + d;
            if (j < 0 || j >= long(track.size())) continue;
            sum += track[j];
            ++n;
        }
        smooth[i] = sum / n;
    }
    Centreline raw(smooth, lumenRadius);
    std::vector<Vec3> resampled;
    for (double s = 0; s < raw.lengthMm(); s += 2.0) resampled.push_back(raw.pointAt(s));
    resampled.push_back(raw.pointAt(raw.lengthMm()));
    return Centreline(std::move(resampled), lumenRadius);
}

namespace {

// The bounding box of every label's voxels, in one pass (hi.x() < 0: the label is absent).
void labelBoxes(const LabelVolume& v, std::array<Vec3i, 256>& lo, std::array<Vec3i, 256>& hi) {
    lo.fill(Vec3i::Constant(INT32_MAX));
    hi.fill(Vec3i::Constant(-1));
    for (int k = 0; k < v.dims.z(); ++k)
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i) {
                const uint8_t l = v.at(i, j, k);
                lo[l] = lo[l].cwiseMin(Vec3i(i, j, k));
                hi[l] = hi[l].cwiseMax(Vec3i(i, j, k));
            }
}

// A label's mask over voxels [a, b] (1 inside the label, 0 elsewhere and outside the volume),
// placed in world millimetres.
vtkSmartPointer<vtkImageData> labelMask(const LabelVolume& v, int label, const Vec3i& a, const Vec3i& b) {
    const Vec3i n = b - a + Vec3i::Ones();
    auto image = vtkSmartPointer<vtkImageData>::New();
    image->SetDimensions(n.x(), n.y(), n.z());
    image->SetSpacing(v.spacingMm.x(), v.spacingMm.y(), v.spacingMm.z());
    const Vec3 origin = v.worldOf(a.x(), a.y(), a.z());
    image->SetOrigin(origin.x(), origin.y(), origin.z());
    auto scalars = vtkSmartPointer<vtkFloatArray>::New();
    scalars->SetNumberOfTuples(vtkIdType(n.x()) * n.y() * n.z());
    float* out = scalars->GetPointer(0);
    size_t idx = 0;
    for (int k = a.z(); k <= b.z(); ++k)
        for (int j = a.y(); j <= b.y(); ++j)
            for (int i = a.x(); i <= b.x(); ++i)
                out[idx++] = (v.inside(i, j, k) && v.at(i, j, k) == label) ? 1.0f : 0.0f;
    image->GetPointData()->SetScalars(scalars);
    return image;
}

// The mask's surface: Gaussian-smoothed by `sigmaVoxels`, then its 0.5 isosurface.
vtkSmartPointer<vtkPolyData> smoothSurface(vtkImageData* image, double sigmaVoxels) {
    auto smooth = vtkSmartPointer<vtkImageGaussianSmooth>::New();
    smooth->SetInputData(image);
    const double s = sigmaVoxels;
    smooth->SetStandardDeviations(s, s, s);
    smooth->SetRadiusFactors(1.6, 1.6, 1.6);
    auto iso = vtkSmartPointer<vtkFlyingEdges3D>::New();
    iso->SetInputConnection(smooth->GetOutputPort());
    iso->SetValue(0, 0.5);
    iso->ComputeNormalsOff();
    iso->ComputeGradientsOff();
    iso->ComputeScalarsOff();
    iso->Update();
    return iso->GetOutput();
}

// Quadric clustering: one representative vertex per cell of a clusterSpacingMm grid; linear
// time (quadric edge collapse was several times slower on these meshes).
vtkSmartPointer<vtkPolyData> decimated(vtkPolyData* surface, double clusterSpacingMm) {
    auto decimate = vtkSmartPointer<vtkQuadricClustering>::New();
    decimate->SetInputData(surface);
    decimate->AutoAdjustNumberOfDivisionsOff();
    double bounds[6];
    surface->GetBounds(bounds);
    const double cs = clusterSpacingMm;
    decimate->SetNumberOfDivisions(std::max(2, int(std::ceil((bounds[1] - bounds[0]) / cs)) + 1),
                                   std::max(2, int(std::ceil((bounds[3] - bounds[2]) / cs)) + 1),
                                   std::max(2, int(std::ceil((bounds[5] - bounds[4]) / cs)) + 1));
    decimate->UseInputPointsOff();
    decimate->UseFeatureEdgesOff();
    decimate->Update();
    return decimate->GetOutput();
}

// A VTK surface's vertices and triangles as the label's mesh.
TriangleMesh meshOf(vtkPolyData* surface, uint8_t label) {
    TriangleMesh mesh;
    mesh.label = label;
    vtkPoints* pts = surface->GetPoints();
    mesh.verticesMm.resize(pts->GetNumberOfPoints());
    for (vtkIdType p = 0; p < pts->GetNumberOfPoints(); ++p) {
        double x[3];
        pts->GetPoint(p, x);
        mesh.verticesMm[p] = Vec3f(float(x[0]), float(x[1]), float(x[2]));
    }
    vtkCellArray* polys = surface->GetPolys();
    mesh.triangles.reserve(polys->GetNumberOfCells());
    auto iter = vtk::TakeSmartPointer(polys->NewIterator());
    for (iter->GoToFirstCell(); !iter->IsDoneWithTraversal(); iter->GoToNextCell()) {
        vtkIdType count;
        const vtkIdType* ids;
        iter->GetCurrentCell(count, ids);
        if (count == 3) mesh.triangles.emplace_back(int(ids[0]), int(ids[1]), int(ids[2]));
    }
    return mesh;
}

} // namespace

std::vector<TriangleMesh> extractMeshes(const LabelVolume& v, const MeshOptions& options) {
    std::array<Vec3i, 256> lo, hi;
    labelBoxes(v, lo, hi);
    std::vector<TriangleMesh> meshes;
    for (int label = 2; label < 256; ++label) {
        if (hi[label].x() < 0) continue;
        const int pad = 2;
        const Vec3i a = (lo[label] - Vec3i::Constant(pad));
        const Vec3i b = (hi[label] + Vec3i::Constant(pad));
        const vtkSmartPointer<vtkPolyData> surface = smoothSurface(labelMask(v, label, a, b), options.smoothingSigmaVoxels);
        if (surface->GetNumberOfPolys() == 0) continue;
        vtkSmartPointer<vtkPolyData> result = surface;
        if (options.clusterSpacingMm > 0 && surface->GetNumberOfPolys() > options.keepBelowTriangles)
            result = decimated(surface, options.clusterSpacingMm);
        meshes.push_back(meshOf(result, static_cast<uint8_t>(label)));
    }
    return meshes;
}

} // namespace teesim::anatomy
