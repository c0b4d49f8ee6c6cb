#include "anatomy/dicom_io.h"

#include "common/error.h"
#include "common/memory.h"

#include <gdcmDict.h>
#include <gdcmDicts.h>
#include <gdcmGlobal.h>
#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmTrace.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <cmath>
#include <filesystem>
#include <sstream>

namespace teesim::anatomy {

namespace fs = std::filesystem;

namespace {

constexpr double kSameDirection = 1e-3;       // direction cosines that differ less are one orientation
constexpr double kEvenSpacingFraction = 0.01; // slice gaps may differ by this fraction of the first
constexpr double kStackToleranceMm = 0.1;     // slices may sit this far off their stack's axis

struct Slice {
    std::string path;
    int width = 0, height = 0;
    Eigen::Vector3d position, rowDir, colDir;  // LPS: the first pixel; along a row (columns), along a column (rows)
    double rowSpacingMm = 0, columnSpacingMm = 0;
    std::vector<float> hu;  // rescaled to HU, rows top-down as stored
    double along = 0;       // position along the stack's normal
};

// The structure of a DICOM Part-10 file, walked before GDCM reads it: Debian's GDCM asserts
// (aborts the program) on some malformed or truncated files instead of failing. Every element,
// sequence, item and pixel fragment must lie inside its container and the file.
class Part10Walker {
public:
    Part10Walker(std::string path, std::vector<unsigned char> bytes) : m_path(std::move(path)), m_b(std::move(bytes)) {}

    // False for a file without the "DICM" mark (no DICOM Part-10 file); throws for a broken one.
    bool check() {
        if (m_b.size() < 132 || std::memcmp(m_b.data() + 128, "DICM", 4) != 0) return false;
        size_t pos = 132;
        std::string syntax;
        while (pos + 8 <= m_b.size() && u16(pos) == 0x0002) {
            const Element e = element(pos, true, m_b.size());
            if (e.elem == 0x0010) syntax = std::string(reinterpret_cast<const char*>(&m_b[e.value]), size_t(e.length));
            pos = e.value + size_t(e.length);
        }
        while (!syntax.empty() && (syntax.back() == '\0' || syntax.back() == ' ')) syntax.pop_back();
        if (syntax.empty()) fail("no transfer syntax in the file meta information");
        if (syntax == "1.2.840.10008.1.2.2") fail("big-endian transfer syntax (retired) is not supported");
        m_explicit = syntax != "1.2.840.10008.1.2";
        if (pos + 8 > m_b.size()) fail("no data set after the file meta information");
        dataset(pos, m_b.size(), false, 0);
        checkImagePixelModule();
        return true;
    }

private:
    struct Element {
        uint16_t group = 0, elem = 0;
        std::string vr;
        uint64_t length = 0;  // 0xFFFFFFFF: undefined
        size_t value = 0;     // offset of the value
    };
    static constexpr uint32_t kUndefined = 0xFFFFFFFFu;
    static constexpr int kMaxDepth = 16;

    // GDCM asserts on out-of-range values of the image pixel module too: they are checked
    // here (a CT slice: one greyscale sample of 8, 16 or 32 bits, one frame).
    void checkImagePixelModule() const {
        auto us = [&](uint16_t elem, const char* name) -> int {
            auto it = m_pixelModule.find(elem);
            if (it == m_pixelModule.end()) fail(std::string("no ") + name);
            if (it->second.length != 2) fail(std::string("a bad ") + name);
            return u16(it->second.value);
        };
        const int samples = us(0x0002, "Samples per Pixel");
        const int rows = us(0x0010, "Rows"), columns = us(0x0011, "Columns");
        const int allocated = us(0x0100, "Bits Allocated"), stored = us(0x0101, "Bits Stored"), high = us(0x0102, "High Bit");
        const int representation = us(0x0103, "Pixel Representation");
        if (samples != 1) fail("Samples per Pixel " + std::to_string(samples) + ": a CT slice has one");
        if (rows < 1 || columns < 1) fail("an empty image");
        if (allocated != 8 && allocated != 16 && allocated != 32) fail("Bits Allocated " + std::to_string(allocated));
        if (stored < 1 || stored > allocated || high != stored - 1) fail("Bits Stored / High Bit do not fit Bits Allocated");
        if (representation > 1) fail("Pixel Representation " + std::to_string(representation));
        if (auto it = m_pixelModule.find(0x0006); it != m_pixelModule.end() && (it->second.length != 2 || u16(it->second.value) > 1))
            fail("a bad Planar Configuration");
        if (auto it = m_pixelModule.find(0x0008); it != m_pixelModule.end()) {
            const std::string frames(reinterpret_cast<const char*>(&m_b[it->second.value]), size_t(it->second.length));
            if (std::atol(frames.c_str()) > 1) fail("a multi-frame image (Number of Frames " + frames + ")");
        }
        auto pi = m_pixelModule.find(0x0004);
        if (pi == m_pixelModule.end()) fail("no Photometric Interpretation");
        std::string photometric(reinterpret_cast<const char*>(&m_b[pi->second.value]), size_t(pi->second.length));
        while (!photometric.empty() && (photometric.back() == ' ' || photometric.back() == '\0')) photometric.pop_back();
        if (photometric != "MONOCHROME1" && photometric != "MONOCHROME2") fail("Photometric Interpretation '" + photometric + "': not a greyscale CT slice");
    }

    [[noreturn]] void fail(const std::string& what) const { throw Error(m_path + ": broken DICOM file (" + what + ")"); }
    uint16_t u16(size_t p) const { return uint16_t(m_b[p] | (m_b[p + 1] << 8)); }
    uint32_t u32(size_t p) const { return uint32_t(m_b[p] | (m_b[p + 1] << 8) | (m_b[p + 2] << 16) | (uint32_t(m_b[p + 3]) << 24)); }

    Element element(size_t pos, bool explicitVr, size_t end) const {
        if (pos + 8 > end) fail("truncated element header");
        Element e;
        e.group = u16(pos);
        e.elem = u16(pos + 2);
        if (e.group == 0xFFFE) {  // item and delimiters: no VR
            e.length = u32(pos + 4);
            e.value = pos + 8;
        } else if (explicitVr) {
            e.vr = std::string(reinterpret_cast<const char*>(&m_b[pos + 4]), 2);
            static const char* const kVrs[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FL", "FD", "IS", "LO", "LT", "OB", "OD", "OF", "OL", "OV",
                                               "OW", "PN", "SH", "SL", "SQ", "SS", "ST", "SV", "TM", "UC", "UI", "UL", "UN", "UR", "US", "UT", "UV"};
            if (std::none_of(std::begin(kVrs), std::end(kVrs), [&](const char* v) { return e.vr == v; })) fail("unknown value representation");
            // GDCM asserts when a standard element carries another VR than its dictionary's.
            const gdcm::VR dictVr = gdcm::Global::GetInstance().GetDicts().GetPublicDict().GetDictEntry(gdcm::Tag(e.group, e.elem)).GetVR();
            if (dictVr != gdcm::VR::INVALID && !dictVr.Compatible(gdcm::VR(gdcm::VR::GetVRType(e.vr.c_str())))) {
                char tag[16];
                std::snprintf(tag, sizeof tag, "%04X,%04X", e.group, e.elem);
                fail(std::string("element (") + tag + ") has value representation " + e.vr + ", the standard says " + dictVr.GetVRString(dictVr));
            }
            static const char* const kLong[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
            if (std::any_of(std::begin(kLong), std::end(kLong), [&](const char* v) { return e.vr == v; })) {
                if (pos + 12 > end) fail("truncated element header");
                e.length = u32(pos + 8);
                e.value = pos + 12;
            } else {
                e.length = u16(pos + 6);
                e.value = pos + 8;
            }
        } else {
            e.length = u32(pos + 4);
            e.value = pos + 8;
            if (e.length == kUndefined) e.vr = "SQ";
        }
        if (e.length != kUndefined && e.value + e.length > end) fail("an element runs past its end");
        return e;
    }

    // Elements from pos to end (or to an item delimiter, inside an undefined-length item);
    // returns the offset after the data set.
    size_t dataset(size_t pos, size_t end, bool untilDelimiter, int depth) {
        if (depth > kMaxDepth) fail("sequences nested too deep");
        while (pos < end) {
            const Element e = element(pos, m_explicit, end);
            if (e.group == 0xFFFE && e.elem == 0xE00D) {
                if (!untilDelimiter) fail("an item delimiter outside an item");
                return e.value;
            }
            if (e.group == 0xFFFE) fail("an item outside a sequence");
            if (depth == 0 && e.group == 0x0028 && e.length != kUndefined) m_pixelModule[e.elem] = e;
            if (e.length == kUndefined) {
                if (e.group == 0x7FE0 && e.elem == 0x0010) pos = fragments(e.value, end);
                else if (e.vr == "SQ" || e.vr == "UN") pos = sequence(e.value, end, true, depth + 1);
                else fail("undefined length outside a sequence or pixel data");
            } else if (e.vr == "SQ") {
                sequence(e.value, e.value + size_t(e.length), false, depth + 1);
                pos = e.value + size_t(e.length);
            } else {
                pos = e.value + size_t(e.length);
            }
        }
        if (untilDelimiter) fail("an item without its delimiter");
        return pos;
    }

    // The items of a sequence; returns the offset after it.
    size_t sequence(size_t pos, size_t end, bool untilDelimiter, int depth) {
        while (pos < end) {
            const Element e = element(pos, false, end);
            if (e.group != 0xFFFE) fail("a sequence holds something other than items");
            if (e.elem == 0xE0DD) {
                if (!untilDelimiter) fail("a sequence delimiter in a sequence of defined length");
                return e.value;
            }
            if (e.elem != 0xE000) fail("a sequence holds something other than items");
            if (e.length == kUndefined) pos = dataset(e.value, end, true, depth);
            else {
                dataset(e.value, e.value + size_t(e.length), false, depth);
                pos = e.value + size_t(e.length);
            }
        }
        if (untilDelimiter) fail("a sequence without its delimiter");
        return pos;
    }

    // Encapsulated (compressed) pixel data: items of defined length up to the delimiter.
    size_t fragments(size_t pos, size_t end) const {
        while (pos < end) {
            const Element e = element(pos, false, end);
            if (e.group != 0xFFFE) fail("broken encapsulated pixel data");
            if (e.elem == 0xE0DD) return e.value;
            if (e.elem != 0xE000 || e.length == kUndefined) fail("broken encapsulated pixel data");
            pos = e.value + size_t(e.length);
        }
        fail("encapsulated pixel data without its delimiter");
    }

    std::string m_path;
    std::vector<unsigned char> m_b;
    bool m_explicit = true;
    std::map<uint16_t, Element> m_pixelModule;  // top-level (0028,xxxx) elements
};

bool checkPart10(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    return Part10Walker(path, std::move(bytes)).check();
}

// Reads one file's image with GDCM (uncompressed and compressed transfer syntaxes alike);
// false for a file that is no DICOM image (a DICOMDIR, a report, a text file).
bool readSlice(const std::string& path, Slice& s) {
    if (!checkPart10(path)) return false;
    gdcm::ImageReader reader;
    reader.SetFileName(path.c_str());
    bool read = false;
    try {
        read = reader.Read();
    } catch (const std::exception& e) {
        throw Error(path + ": cannot read DICOM (" + e.what() + ")");
    }
    if (!read) return false;
    const gdcm::Image& img = reader.GetImage();
    if (img.GetNumberOfDimensions() < 2) return false;
    const unsigned int* d = img.GetDimensions();
    if (img.GetNumberOfDimensions() == 3 && d[2] != 1) throw Error(path + ": a multi-frame DICOM file; give a series of single-slice files");
    const gdcm::PixelFormat& pf = img.GetPixelFormat();
    if (pf.GetSamplesPerPixel() != 1) throw Error(path + ": not a greyscale CT slice (" + std::to_string(pf.GetSamplesPerPixel()) + " samples per pixel)");
    const int bits = pf.GetBitsAllocated();
    if (bits != 8 && bits != 16 && bits != 32) throw Error(path + ": " + std::to_string(bits) + "-bit pixels are not supported");
    if (d[0] < 1 || d[1] < 1 || d[0] > 8192 || d[1] > 8192) throw Error(path + ": implausible image size");
    const size_t pixels = size_t(d[0]) * size_t(d[1]);
    const size_t bytes = pixels * size_t(bits / 8);
    if (img.GetBufferLength() != bytes) throw Error(path + ": pixel data of " + std::to_string(img.GetBufferLength()) + " bytes, expected " + std::to_string(bytes));
    std::vector<char> buffer(bytes);
    bool decoded = false;
    try {
        decoded = img.GetBuffer(buffer.data());
    } catch (const std::exception& e) {
        throw Error(path + ": cannot decode the pixel data (" + e.what() + ")");
    }
    if (!decoded) throw Error(path + ": cannot decode the pixel data (transfer syntax " + std::string(img.GetTransferSyntax().GetString() ? img.GetTransferSyntax().GetString() : "?") + ")");
    s.path = path;
    s.width = int(d[0]);
    s.height = int(d[1]);
    const double* ipp = img.GetOrigin();
    const double* iop = img.GetDirectionCosines();
    const double* sp = img.GetSpacing();  // x (between columns), y (between rows)
    s.position = Eigen::Vector3d(ipp[0], ipp[1], ipp[2]);
    s.rowDir = Eigen::Vector3d(iop[0], iop[1], iop[2]);
    s.colDir = Eigen::Vector3d(iop[3], iop[4], iop[5]);
    s.columnSpacingMm = sp[0];
    s.rowSpacingMm = sp[1];
    if (!s.position.allFinite() || !(std::abs(s.rowDir.norm() - 1) < 0.01) || !(std::abs(s.colDir.norm() - 1) < 0.01) ||
        !(std::abs(s.rowDir.dot(s.colDir)) < 0.01))
        throw Error(path + ": no valid Image Position/Orientation (Patient): the slice cannot be placed");
    if (!(s.rowSpacingMm > 0 && s.columnSpacingMm > 0 && std::isfinite(s.rowSpacingMm) && std::isfinite(s.columnSpacingMm)))
        throw Error(path + ": no valid Pixel Spacing");
    const double slope = img.GetSlope(), intercept = img.GetIntercept();
    if (!std::isfinite(slope) || !std::isfinite(intercept)) throw Error(path + ": no valid Rescale Slope/Intercept");
    const bool sign = pf.GetPixelRepresentation() == 1;
    s.hu.resize(pixels);
    for (size_t i = 0; i < pixels; ++i) {
        double v;
        if (bits == 8) v = sign ? double(int8_t(buffer[i])) : double(uint8_t(buffer[i]));
        else if (bits == 16) {
            uint16_t u;
            std::memcpy(&u, buffer.data() + 2 * i, 2);
            v = sign ? double(int16_t(u)) : double(u);
        } else {
            uint32_t u;
            std::memcpy(&u, buffer.data() + 4 * i, 4);
            v = sign ? double(int32_t(u)) : double(u);
        }
        s.hu[i] = float(v * slope + intercept);
    }
    return true;
}

} // namespace

NiftiImage readDicomSeries(const std::string& dir) {
    // GDCM reports through its trace streams (stderr); its failures reach the user as errors.
    gdcm::Trace::SetWarning(false);
    gdcm::Trace::SetError(false);
    gdcm::Trace::SetDebug(false);
    if (!fs::is_directory(dir)) throw Error(dir + ": not a folder (a DICOM series is a folder of slice files)");
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(dir))
        if (e.is_regular_file() && e.path().filename().string()[0] != '.') files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
    if (files.size() > size_t(kMaxDicomSlices)) throw Error(dir + ": more than " + std::to_string(kMaxDicomSlices) + " files");

    std::vector<Slice> slices;
    for (const auto& f : files) {
        Slice s;
        if (!readSlice(f, s)) continue;
        if (!slices.empty()) {
            const Slice& a = slices.front();
            if (s.width != a.width || s.height != a.height)
                throw Error(f + ": " + std::to_string(s.width) + "x" + std::to_string(s.height) + " pixels, but " + a.path + " has " +
                            std::to_string(a.width) + "x" + std::to_string(a.height) + " (two series in one folder?)");
            if ((s.rowDir - a.rowDir).norm() > kSameDirection || (s.colDir - a.colDir).norm() > kSameDirection)
                throw Error(f + ": another orientation than " + a.path + " (two series in one folder?)");
            if (std::abs(s.rowSpacingMm - a.rowSpacingMm) > 1e-4 || std::abs(s.columnSpacingMm - a.columnSpacingMm) > 1e-4)
                throw Error(f + ": another pixel spacing than " + a.path);
        }
        requireMemory(f, uint64_t(s.width) * uint64_t(s.height) * 4 * (slices.size() + 2), "to read this DICOM series");
        slices.push_back(std::move(s));
    }
    if (slices.size() < 2)
        throw Error(dir + ": " + (slices.empty() ? std::string("no DICOM image in this folder") : "one DICOM slice is not a CT volume"));

    // Stack along the normal, evenly.
    const Eigen::Vector3d normal = slices.front().rowDir.cross(slices.front().colDir).normalized();
    for (auto& s : slices) s.along = s.position.dot(normal);
    std::sort(slices.begin(), slices.end(), [](const Slice& a, const Slice& b) { return a.along < b.along; });
    const double gap0 = slices[1].along - slices[0].along;
    for (size_t k = 1; k < slices.size(); ++k) {
        const double gap = slices[k].along - slices[k - 1].along;
        if (gap < 1e-3)
            throw Error(slices[k].path + " and " + slices[k - 1].path + ": two slices at one position (two series in one folder?)");
        if (std::abs(gap - gap0) > kEvenSpacingFraction * gap0) {
            std::ostringstream o;
            o << dir << ": the slices are not evenly spaced (" << gap0 << " mm, then " << gap << " mm before " << slices[k].path
              << "): a slice is missing, or the folder mixes series";
            throw Error(o.str());
        }
        const Eigen::Vector3d off = slices[k].position - slices[0].position;
        if ((off - off.dot(normal) * normal).norm() > kStackToleranceMm)
            throw Error(slices[k].path + ": not stacked along the slices' normal (a tilted gantry is not supported)");
    }

    const Slice& first = slices.front();
    const int w = first.width, h = first.height;
    NiftiImage out;
    out.path = dir;
    out.dims = Vec3i(w, h, int(slices.size()));
    out.description = "DICOM series";
    out.hasOrientation = true;
    out.values.resize(size_t(w) * size_t(h) * slices.size());
    for (size_t k = 0; k < slices.size(); ++k)
        std::copy(slices[k].hu.begin(), slices[k].hu.end(), out.values.begin() + ptrdiff_t(k * size_t(h) * size_t(w)));
    // Voxel (i, j, k) = column i, row j, slice k; LPS -> RAS flips x and y.
    const Eigen::Vector3d lpsToRas(-1, -1, 1);
    out.worldFromIndex = Eigen::Matrix4d::Identity();
    out.worldFromIndex.block<3, 1>(0, 0) = (first.columnSpacingMm * first.rowDir).cwiseProduct(lpsToRas);
    out.worldFromIndex.block<3, 1>(0, 1) = (first.rowSpacingMm * first.colDir).cwiseProduct(lpsToRas);
    out.worldFromIndex.block<3, 1>(0, 2) = (gap0 * normal).cwiseProduct(lpsToRas);
    out.worldFromIndex.block<3, 1>(0, 3) = first.position.cwiseProduct(lpsToRas);
    return out;
}

} // namespace teesim::anatomy
