#include "anatomy/nifti_io.h"

#include "anatomy/vtk_errors.h"

#include "common/atomic_file.h"
#include "common/error.h"
#include "common/json_util.h"
#include "common/memory.h"

#include <vtkCallbackCommand.h>
#include <vtkCommand.h>
#include <vtkDataArray.h>
#include <vtkExecutive.h>
#include <vtkImageData.h>
#include <vtkMatrix4x4.h>
#include <vtkNIFTIImageHeader.h>
#include <vtkNIFTIImageReader.h>
#include <vtkNIFTIImageWriter.h>
#include <vtkOutputWindow.h>
#include <vtkPointData.h>
#include <vtkSmartPointer.h>
#include <vtkShortArray.h>
#include <vtkUnsignedCharArray.h>

#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace teesim::anatomy {

namespace fs = std::filesystem;

namespace {

// Deflate's limit: at most about 1032 output bytes per compressed byte.
constexpr double kMaxGzipRatio = 1032.0;

using detail::firstLine;
using ErrorCatcher = detail::VtkErrorCatcher;

bool hasNiftiExtension(const std::string& path) {
    auto ends = [&](const char* e) {
        const std::string ext(e);
        return path.size() >= ext.size() && path.compare(path.size() - ext.size(), ext.size(), ext) == 0;
    };
    return ends(".nii") || ends(".nii.gz");
}

// The NIfTI-1 header as stored (348 bytes), read with zlib (plain and gzip files alike) and
// checked field by field before VTK sees the file: VTK's reader trusts it, and crashed on
// some headers (an unknown datatype in an Analyze-style header) or allocated what they said.
struct RawNiftiHeader {
    int32_t sizeofHdr;
    char pad1[36];
    int16_t dim[8];
    float intent[3];
    int16_t intentCode, datatype, bitpix, sliceStart;
    float pixdim[8];
    float voxOffset, sclSlope, sclInter;
    int16_t sliceEnd;
    char sliceCode, xyztUnits;
    float calMax, calMin, sliceDuration, toffset;
    int32_t glmax, glmin;
    char descrip[80], auxFile[24];
    int16_t qformCode, sformCode;
    float quatern[6];
    float srow[12];
    char intentName[16], magic[4];
};
static_assert(sizeof(RawNiftiHeader) == 348, "the NIfTI-1 header is 348 bytes");

template <class T>
void swapBytes(T& v) {
    auto* b = reinterpret_cast<unsigned char*>(&v);
    std::reverse(b, b + sizeof(T));
}

void swapHeader(RawNiftiHeader& h) {
    swapBytes(h.sizeofHdr);
    for (auto& d : h.dim) swapBytes(d);
    for (auto& f : h.intent) swapBytes(f);
    for (auto* v : {&h.intentCode, &h.datatype, &h.bitpix, &h.sliceStart, &h.sliceEnd, &h.qformCode, &h.sformCode}) swapBytes(*v);
    for (auto& f : h.pixdim) swapBytes(f);
    for (auto* f : {&h.voxOffset, &h.sclSlope, &h.sclInter, &h.calMax, &h.calMin, &h.sliceDuration, &h.toffset}) swapBytes(*f);
    for (auto& f : h.quatern) swapBytes(f);
    for (auto& f : h.srow) swapBytes(f);
}

RawNiftiHeader readRawHeader(const std::string& path) {
    RawNiftiHeader h{};
    gzFile f = gzopen(path.c_str(), "rb");
    if (!f) throw Error(path + ": cannot open");
    const int n = gzread(f, &h, sizeof h);
    gzclose(f);
    if (n != int(sizeof h)) throw Error(path + ": truncated NIfTI file (shorter than its 348-byte header, or corrupt compression)");
    if (h.sizeofHdr == 540 || h.sizeofHdr == 0x1c020000) throw Error(path + ": NIfTI-2 files are not supported (save it as NIfTI-1)");
    if (h.sizeofHdr == 0x5c010000) swapHeader(h);  // big-endian file
    if (h.sizeofHdr != 348) throw Error(path + ": not a NIfTI-1 file (sizeof_hdr is " + std::to_string(h.sizeofHdr) + ", not 348)");
    if (std::memcmp(h.magic, "n+1", 4) != 0)
        throw Error(path + ": not a single-file NIfTI-1 image (magic is not \"n+1\"; Analyze and .hdr/.img pairs are not supported)");
    return h;
}

// Bits per voxel of the datatypes a label map may use (0: not one of them).
int bitsOfDatatype(int datatype) {
    switch (datatype) {
        case vtkNIFTIImageHeader::TypeUInt8:
        case vtkNIFTIImageHeader::TypeInt8: return 8;
        case vtkNIFTIImageHeader::TypeInt16:
        case vtkNIFTIImageHeader::TypeUInt16: return 16;
        case vtkNIFTIImageHeader::TypeInt32:
        case vtkNIFTIImageHeader::TypeUInt32:
        case vtkNIFTIImageHeader::TypeFloat32: return 32;
        case vtkNIFTIImageHeader::TypeInt64:
        case vtkNIFTIImageHeader::TypeUInt64:
        case vtkNIFTIImageHeader::TypeFloat64: return 64;
        default: return 0;
    }
}

// Every header field VTK acts on, checked before it allocates or reads the voxels.
void validateNiftiHeader(const std::string& path, const RawNiftiHeader& h) {
    const int rank = h.dim[0];
    if (rank < 1 || rank > 7) throw Error(path + ": bad NIfTI header: dim[0] = " + std::to_string(rank) + " (must be 1..7)");
    double voxels = 1;
    for (int i = 1; i <= rank; ++i) {
        if (h.dim[i] < 1) throw Error(path + ": bad NIfTI header: dim[" + std::to_string(i) + "] = " + std::to_string(h.dim[i]) + " (must be >= 1)");
        voxels *= double(h.dim[i]);
    }
    if (voxels > double(kMaxNiftiVoxels))
        throw Error(path + ": NIfTI image too large: " + (voxels < 9e18 ? std::to_string(int64_t(voxels)) : numberText(voxels)) + " voxels (at most " +
                    std::to_string(kMaxNiftiVoxels) + ")");
    for (int i = 1; i <= std::min(rank, 3); ++i) {
        const double sp = std::abs(h.pixdim[i]);
        if (!std::isfinite(sp) || sp <= 0)
            throw Error(path + ": bad NIfTI header: pixdim[" + std::to_string(i) + "] = " + numberText(h.pixdim[i]) +
                        " (voxel spacing must be finite and positive)");
    }
    const int bits = bitsOfDatatype(h.datatype);
    if (bits == 0) throw Error(path + ": unsupported NIfTI datatype " + std::to_string(h.datatype) + " (integer or float voxels expected)");
    if (h.bitpix != bits)
        throw Error(path + ": bad NIfTI header: bitpix " + std::to_string(h.bitpix) + " does not match datatype " +
                    std::to_string(h.datatype) + " (" + std::to_string(bits) + " bits)");
    if (!std::isfinite(h.voxOffset) || h.voxOffset < 348 || h.voxOffset > 1e12)
        throw Error(path + ": bad NIfTI header: vox_offset " + numberText(h.voxOffset) + " (must be at least 348)");
    if (!std::isfinite(h.sclSlope) || !std::isfinite(h.sclInter))
        throw Error(path + ": bad NIfTI header: scl_slope/scl_inter are not finite numbers");
    if (h.qformCode < 0 || h.qformCode > 4 || h.sformCode < 0 || h.sformCode > 4)
        throw Error(path + ": bad NIfTI header: qform_code " + std::to_string(h.qformCode) + ", sform_code " + std::to_string(h.sformCode) +
                    " (must be 0..4)");
    // The orientation must be invertible: finite parameters, and a non-singular sform.
    for (float q : h.quatern)
        if (!std::isfinite(q)) throw Error(path + ": bad NIfTI header: the qform has a non-finite parameter");
    if (h.sformCode > 0) {
        Eigen::Matrix3d r;
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 4; ++j) {
                if (!std::isfinite(h.srow[4 * i + j])) throw Error(path + ": bad NIfTI header: the sform has a non-finite entry");
                if (j < 3) r(i, j) = h.srow[4 * i + j];
            }
        if (!(std::abs(r.determinant()) > 1e-9)) throw Error(path + ": bad NIfTI header: the sform matrix cannot be inverted");
    }
    const double payload = voxels * bits / 8.0;
    const double size = double(fs::file_size(path));
    const bool compressed = !(path.size() > 4 && path.compare(path.size() - 4, 4, ".nii") == 0);
    if (!compressed) {
        // An uncompressed file must hold the payload the header promises.
        if (double(h.voxOffset) > size)
            throw Error(path + ": bad NIfTI header: vox_offset " + numberText(h.voxOffset) + " lies outside the file");
        if (double(h.voxOffset) + payload > size)
            throw Error(path + ": truncated NIfTI data: the header promises " + std::to_string(int64_t(payload)) + " bytes after offset " +
                        numberText(h.voxOffset) + ", the file has " + std::to_string(int64_t(size)));
    } else if (payload > size * kMaxGzipRatio) {
        // Beyond what deflate can reach from this many bytes: truncated, or a header that lies.
        throw Error(path + ": truncated NIfTI data: the header promises " + std::to_string(int64_t(payload)) + " bytes, more than " +
                    std::to_string(int64_t(size)) + " compressed bytes can hold");
    }
    // What reading costs: the file's voxels as VTK holds them, their float copy and a label map.
    requireMemory(path, uint64_t(payload) + 5 * uint64_t(voxels), "to read this NIfTI image");
}

} // namespace

NiftiImage readNiftiImage(const std::string& path) {
    if (!fs::exists(path)) throw Error(path + ": no such file");
    if (!fs::is_regular_file(path)) throw Error(path + ": not a regular file");
    if (!hasNiftiExtension(path)) throw Error(path + ": not a NIfTI file (expected .nii or .nii.gz)");
    if (fs::file_size(path) < 348 && path.size() > 4 && path.substr(path.size() - 4) == ".nii")
        throw Error(path + ": truncated NIfTI file (shorter than its 348-byte header)");

    // The header first: VTK allocates and reads whatever it says (a zero dimension crashed
    // it, huge ones ran for minutes, an Analyze-style one with an unknown datatype crashed it).
    const RawNiftiHeader raw = readRawHeader(path);
    validateNiftiHeader(path, raw);
    auto reader = vtkSmartPointer<vtkNIFTIImageReader>::New();
    if (!reader->CanReadFile(path.c_str())) throw Error(path + ": not a readable NIfTI-1 file (bad header)");
    ErrorCatcher errors(reader);
    ErrorCatcher pipelineErrors(reader->GetExecutive());
    reader->SetFileName(path.c_str());
    reader->UpdateInformation();
    if (!errors.message.empty()) throw Error(path + ": cannot read NIfTI header (" + firstLine(errors.message) + ")");
    reader->Update();
    if (errors.message.empty()) errors.message = pipelineErrors.message;
    if (!errors.message.empty()) throw Error(path + ": cannot read NIfTI (" + firstLine(errors.message) + ")");
    vtkImageData* img = reader->GetOutput();
    int d[3];
    img->GetDimensions(d);
    vtkDataArray* scalars = img->GetPointData() ? img->GetPointData()->GetScalars() : nullptr;
    const vtkIdType expected = vtkIdType(d[0]) * d[1] * d[2];
    if (!scalars || expected <= 0 || scalars->GetNumberOfTuples() != expected)
        throw Error(path + ": truncated or empty NIfTI data");
    if (scalars->GetNumberOfComponents() != 1)
        throw Error(path + ": expected one value per voxel, found " + std::to_string(scalars->GetNumberOfComponents()) + " components");
    if (reader->GetTimeDimension() > 1) throw Error(path + ": 4D images are not supported (one 3D volume per file)");

    double sp[3], org[3];
    img->GetSpacing(sp);
    img->GetOrigin(org);
    for (int c = 0; c < 3; ++c)
        if (!(sp[c] > 0) || !std::isfinite(sp[c])) throw Error(path + ": invalid voxel spacing");
    vtkMatrix4x4* m = reader->GetSFormMatrix() ? reader->GetSFormMatrix() : reader->GetQFormMatrix();
    Eigen::Matrix4d worldFromVtk = Eigen::Matrix4d::Identity();
    if (m)
        for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) worldFromVtk(r, c) = m->GetElement(r, c);
    Eigen::Matrix4d vtkFromIndex = Eigen::Matrix4d::Identity();
    for (int c = 0; c < 3; ++c) {
        vtkFromIndex(c, c) = sp[c];
        vtkFromIndex(c, 3) = org[c];
    }

    NiftiImage out;
    out.path = path;
    out.dims = Vec3i(d[0], d[1], d[2]);
    out.worldFromIndex = worldFromVtk * vtkFromIndex;
    if (!out.worldFromIndex.allFinite() || !(std::abs(out.worldFromIndex.block<3, 3>(0, 0).determinant()) > 1e-12))
        throw Error(path + ": bad NIfTI header: the voxel-to-world transform cannot be inverted");
    out.description = std::string(raw.descrip, strnlen(raw.descrip, sizeof raw.descrip));
    out.hasOrientation = raw.qformCode > 0 || raw.sformCode > 0;
    out.values.resize(size_t(expected));
    for (vtkIdType n = 0; n < expected; ++n) out.values[size_t(n)] = float(scalars->GetComponent(n, 0));
    return out;
}

LabelVolume labelsFromImage(const NiftiImage& image) {
    const std::string& path = image.path;
    const Vec3i& d = image.dims;
    // The 3x3 part must be a signed permutation of the spacing: each data axis maps to one
    // RAS axis.
    int axisOf[3];
    int signOf[3];
    double spacing[3];
    for (int c = 0; c < 3; ++c) {
        const Eigen::Vector3d col = image.worldFromIndex.block<3, 1>(0, c);
        int best = 0;
        for (int r = 1; r < 3; ++r)
            if (std::abs(col[r]) > std::abs(col[best])) best = r;
        spacing[c] = col.norm();
        if ((col.norm() - std::abs(col[best])) > 1e-3 * col.norm())
            throw Error(path + ": oblique orientation is not supported for a label map (the image axes must be aligned with RAS)");
        axisOf[c] = best;
        signOf[c] = col[best] > 0 ? 1 : -1;
    }
    if (axisOf[0] == axisOf[1] || axisOf[1] == axisOf[2] || axisOf[0] == axisOf[2])
        throw Error(path + ": degenerate orientation matrix");

    LabelVolume v;
    int srcDimOfAxis[3];
    for (int c = 0; c < 3; ++c) {
        v.dims[axisOf[c]] = d[c];
        v.spacingMm[axisOf[c]] = spacing[c];
        srcDimOfAxis[axisOf[c]] = c;
    }
    // World position of data index 0 along each axis, then the RAS-minimum corner.
    const Eigen::Vector3d p0 = image.worldFromIndex.block<3, 1>(0, 3);
    for (int a = 0; a < 3; ++a) {
        const int c = srcDimOfAxis[a];
        v.originMm[a] = signOf[c] > 0 ? p0[a] : p0[a] - (d[c] - 1) * spacing[c];
    }
    v.voxels.assign(image.values.size(), 0);
    size_t n = 0;
    for (int k = 0; k < d[2]; ++k)
        for (int j = 0; j < d[1]; ++j)
            for (int i = 0; i < d[0]; ++i, ++n) {
                const float value = image.values[n];
                if (!(value >= 0 && value <= 255) || value != std::floor(value))
                    throw Error(path + ": voxel value " + std::to_string(value) + " is not a label in 0..255");
                const int src[3] = {i, j, k};
                int dst[3];
                for (int c = 0; c < 3; ++c) {
                    const int a = axisOf[c];
                    dst[a] = signOf[c] > 0 ? src[c] : d[c] - 1 - src[c];
                }
                v.at(dst[0], dst[1], dst[2]) = static_cast<uint8_t>(value);
            }
    return v;
}

LabelVolume readNiftiLabels(const std::string& path) { return labelsFromImage(readNiftiImage(path)); }

std::string readNiftiDescription(const std::string& path) {
    const RawNiftiHeader raw = readRawHeader(path);
    return std::string(raw.descrip, strnlen(raw.descrip, sizeof raw.descrip));
}

namespace {

// One writer for every voxel type: an axis-aligned grid stored in the given orientation,
// qform = sform, atomic (temp file + rename).
template <class Array, class T>
void writeNifti(const std::string& path, const LabelVolume& grid, const T* values, const NiftiWriteOptions& options) {
    if (!hasNiftiExtension(path)) throw Error(path + ": output must end in .nii or .nii.gz");
    const Vec3i& d = grid.dims;
    const bool lps = options.orientation == NiftiOrientation::Lps;
    auto image = vtkSmartPointer<vtkImageData>::New();
    image->SetDimensions(d.x(), d.y(), d.z());
    image->SetSpacing(grid.spacingMm.x(), grid.spacingMm.y(), grid.spacingMm.z());
    image->SetOrigin(0, 0, 0);
    auto data = vtkSmartPointer<Array>::New();
    data->SetNumberOfTuples(vtkIdType(grid.voxelCount()));
    T* out = data->GetPointer(0);
    if (!lps) {
        std::copy(values, values + grid.voxelCount(), out);
    } else {
        // Stored index i runs from the patient's left to right (x flipped), j from anterior
        // to posterior (y flipped): a CT scanner's LPS order.
        size_t n = 0;
        for (int k = 0; k < d.z(); ++k)
            for (int j = 0; j < d.y(); ++j)
                for (int i = 0; i < d.x(); ++i, ++n) out[n] = values[grid.index(d.x() - 1 - i, d.y() - 1 - j, k)];
    }
    image->GetPointData()->SetScalars(data);

    auto m = vtkSmartPointer<vtkMatrix4x4>::New();
    m->Identity();
    const Vec3 far = grid.worldMax();
    if (lps) {
        m->SetElement(0, 0, -1);
        m->SetElement(1, 1, -1);
    }
    m->SetElement(0, 3, lps ? far.x() : grid.originMm.x());
    m->SetElement(1, 3, lps ? far.y() : grid.originMm.y());
    m->SetElement(2, 3, grid.originMm.z());

    // Temp file keeps the extension so the writer picks the same compression.
    const fs::path target(path);
    const std::string ext = path.size() > 7 && path.substr(path.size() - 7) == ".nii.gz" ? ".nii.gz" : ".nii";
    const std::string tmp = (target.parent_path() / ("." + target.filename().string() + ".tmp" + ext)).string();
    auto writer = vtkSmartPointer<vtkNIFTIImageWriter>::New();
    ErrorCatcher errors(writer);
    writer->SetInputData(image);
    writer->SetFileName(tmp.c_str());
    writer->SetQFormMatrix(m);
    writer->SetSFormMatrix(m);
    if (!options.description.empty()) writer->SetDescription(options.description.c_str());
    writer->Write();
    if (!errors.message.empty() || !fs::exists(tmp)) {
        std::error_code ec;
        fs::remove(tmp, ec);
        throw Error(path + ": cannot write NIfTI (" + firstLine(errors.message.empty() ? "write failed" : errors.message) + ")");
    }
    commitAtomic(tmp, path);
}

} // namespace

void writeNiftiLabels(const std::string& path, const LabelVolume& volume, const NiftiWriteOptions& options) {
    writeNifti<vtkUnsignedCharArray>(path, volume, volume.voxels.data(), options);
}

void writeNiftiInt16(const std::string& path, const LabelVolume& grid, const std::vector<int16_t>& values,
                     const NiftiWriteOptions& options) {
    TEE_CHECK_EQ(values.size(), grid.voxelCount());
    writeNifti<vtkShortArray>(path, grid, values.data(), options);
}

std::string landmarkSidecarPath(const std::string& niftiPath) {
    std::string stem = niftiPath;
    for (const char* ext : {".nii.gz", ".nii"}) {
        const std::string e(ext);
        if (stem.size() > e.size() && stem.compare(stem.size() - e.size(), e.size(), e) == 0) {
            stem.resize(stem.size() - e.size());
            break;
        }
    }
    return stem + ".landmarks.json";
}

void writeLandmarkSidecar(const std::string& niftiPath, const Landmarks& landmarks) {
    Json j;
    j["format"] = "tee-landmarks";
    j["version"] = 1;
    j["frame"] = "RAS mm";
    j["landmarks"] = landmarks.toJson();
    writeFileAtomic(landmarkSidecarPath(niftiPath), j.dump(2) + "\n");
}

std::optional<Landmarks> readLandmarkSidecar(const std::string& niftiPath) {
    const std::string path = landmarkSidecarPath(niftiPath);
    if (!fs::exists(path)) return std::nullopt;
    const Json j = loadJsonFile(path);
    if (!j.is_object() || j.value("format", Json()) != "tee-landmarks")
        throw Error(path + ": not a landmark file (field 'format' must be \"tee-landmarks\")");
    return Landmarks::fromJson(requireField<Json>(j, "landmarks", path), path);
}

} // namespace teesim::anatomy
