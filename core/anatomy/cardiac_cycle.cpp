#include "anatomy/cardiac_cycle.h"

#include "common/error.h"
#include "common/rng.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

namespace teesim::anatomy {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr uint64_t kCardiacSeedSalt = 0xca4d1acull;  // the cardiac draw's own stream of a patient's seed
constexpr double kDiastasisOpening = 0.4;           // the mitral valve's partial closure in diastasis

// 0 to 1 with zero rate at both ends (u clamped to [0, 1]).
double smooth(double u) { return 0.5 * (1 - std::cos(kPi * std::clamp(u, 0.0, 1.0))); }
// Where t lies in [from, to), as a share (an empty interval counts as done).
double progress(double t, double from, double to) { return to > from ? (t - from) / (to - from) : 1.0; }
double frac(double x) { return x - std::floor(x); }

} // namespace

const char* toString(CardiacStage s) {
    switch (s) {
    case CardiacStage::IsovolumicContraction: return "isovolumic contraction";
    case CardiacStage::Ejection: return "ejection";
    case CardiacStage::IsovolumicRelaxation: return "isovolumic relaxation";
    case CardiacStage::RapidFilling: return "rapid filling";
    case CardiacStage::Diastasis: return "diastasis";
    case CardiacStage::AtrialContraction: return "atrial contraction";
    }
    return "";
}

const settings::Table<CardiacParameters>& CardiacParameters::fields() {
    using settings::between;
    using C = CardiacParameters;
    static const settings::Table<C> table = {
        {"heart_rate_bpm", &C::heartRateBpm, between(40, 150), "bpm", "heart rate"},
        {"ejection_fraction", &C::ejectionFraction, between(0.10, 0.80), "", "the LV's ejection fraction"},
        {"mapse_mm", &C::mapseMm, between(0, 30), "mm", "mitral annular plane systolic excursion"},
        {"tapse_mm", &C::tapseMm, between(0, 40), "mm", "tricuspid annular plane systolic excursion"},
        {"wall_thickening", &C::wallThickening, between(0, 1), "", "systolic thickening of the myocardium (share of its diastolic thickness)"},
        {"rv_stroke_ratio", &C::rvStrokeRatio, between(0.5, 1.5), "", "the RV's stroke volume over the LV's"},
    };
    return table;
}

Json CardiacParameters::toJson() const {
    Json j = Json::object();
    settings::write(*this, fields(), j);
    return j;
}

CardiacParameters CardiacParameters::fromJson(const Json& j, const std::string& context) {
    CardiacParameters p;
    settings::read(p, fields(), j, context);
    p.validate(context);
    return p;
}

void CardiacParameters::validate(const std::string& context) const { settings::validate(*this, fields(), context); }

CardiacParameters cohortCardiacParameters(uint64_t patientSeed) {
    Rng rng(patientSeed ^ kCardiacSeedSalt);
    CardiacParameters p;
    p.heartRateBpm = rng.uniform(55, 95);
    p.ejectionFraction = rng.uniform(0.55, 0.70);
    p.mapseMm = rng.uniform(12, 16);
    p.tapseMm = rng.uniform(18, 25);
    p.wallThickening = rng.uniform(0.30, 0.60);
    p.rvStrokeRatio = rng.uniform(0.95, 1.05);
    return p;
}

CardiacTiming cardiacTiming(double heartRateBpm) {
    CardiacTiming t;
    t.cycleS = 60.0 / heartRateBpm;
    t.contractionEndS = kContractionS;
    t.ejectionEndS = kEjectionEndAt70S - kEjectionEndSlopeSPerBpm * (heartRateBpm - 70);
    t.relaxationEndS = t.ejectionEndS + kRelaxationS;
    t.atrialStartS = t.cycleS - std::min(kAtrialS, kAtrialMaxCycleShare * t.cycleS);
    // Rapid filling takes at most 60 % of what is left between the mitral valve opening and the
    // atrial kick, so a fast heart keeps a short diastasis.
    t.rapidFillingEndS = t.relaxationEndS + std::min(kRapidFillingMaxS, 0.6 * (t.atrialStartS - t.relaxationEndS));
    return t;
}

CardiacCycle::CardiacCycle(const CardiacParameters& p) : m_p(p), m_t(cardiacTiming(p.heartRateBpm)) {
    m_p.validate();
    if (m_t.atrialStartS <= m_t.relaxationEndS) throw Error("cardiac cycle: no diastole left at " + std::to_string(p.heartRateBpm) + " bpm");
}

double CardiacCycle::phaseAt(double seconds) const { return frac(seconds / m_t.cycleS); }
double CardiacCycle::secondsOf(double phase) const { return frac(phase) * m_t.cycleS; }

double CardiacCycle::phaseOfText(const std::string& text) const {
    if (text == "ed") return 0.0;
    if (text == "es") return phaseAt(m_t.ejectionEndS);
    char* end = nullptr;
    const double p = std::strtod(text.c_str(), &end);
    if (text.empty() || end == text.c_str() || *end != '\0' || !(p >= 0 && p < 1))
        throw Error("cardiac phase '" + text + "': give a number in [0, 1) or 'ed' / 'es'");
    return p;
}

CardiacStage CardiacCycle::stage(double phase) const {
    const double t = secondsOf(phase);
    if (t < m_t.contractionEndS) return CardiacStage::IsovolumicContraction;
    if (t < m_t.ejectionEndS) return CardiacStage::Ejection;
    if (t < m_t.relaxationEndS) return CardiacStage::IsovolumicRelaxation;
    if (t < m_t.rapidFillingEndS) return CardiacStage::RapidFilling;
    if (t < m_t.atrialStartS) return CardiacStage::Diastasis;
    return CardiacStage::AtrialContraction;
}

double CardiacCycle::filledShare(double t) const {
    if (t < m_t.relaxationEndS) return 0;
    if (t < m_t.rapidFillingEndS) return kRapidFillingShare * smooth(progress(t, m_t.relaxationEndS, m_t.rapidFillingEndS));
    if (t < m_t.atrialStartS) return kRapidFillingShare + kDiastasisShare * smooth(progress(t, m_t.rapidFillingEndS, m_t.atrialStartS));
    return kRapidFillingShare + kDiastasisShare + (1 - kRapidFillingShare - kDiastasisShare) * smooth(progress(t, m_t.atrialStartS, m_t.cycleS));
}

double CardiacCycle::lvVolume(double phase) const {
    const double t = secondsOf(phase), ef = m_p.ejectionFraction;
    if (t < m_t.contractionEndS) return 1;
    if (t < m_t.ejectionEndS) return 1 - ef * smooth(progress(t, m_t.contractionEndS, m_t.ejectionEndS));
    return 1 - ef + ef * filledShare(t);
}

double CardiacCycle::contraction(double phase) const { return (1 - lvVolume(phase)) / m_p.ejectionFraction; }

double CardiacCycle::rvVolume(double phase, double rvEdOverLvEd) const {
    return 1 - m_p.rvStrokeRatio * (1 - lvVolume(phase)) / rvEdOverLvEd;
}

double CardiacCycle::atrialStore(double t) const {
    const double r = kAtrialReservoirShare, afterE = r * (1 - kPassiveEmptyingShare);
    if (t < m_t.relaxationEndS) return r * smooth(progress(t, 0, m_t.relaxationEndS));
    if (t < m_t.rapidFillingEndS) return r - (r - afterE) * smooth(progress(t, m_t.relaxationEndS, m_t.rapidFillingEndS));
    const double beforeA = afterE + r * kDiastasisRefillShare;
    if (t < m_t.atrialStartS) return afterE + (beforeA - afterE) * smooth(progress(t, m_t.rapidFillingEndS, m_t.atrialStartS));
    return beforeA * (1 - smooth(progress(t, m_t.atrialStartS, m_t.cycleS)));
}

double CardiacCycle::laVolume(double phase, double laEdOverLvEd) const {
    return 1 + m_p.ejectionFraction / laEdOverLvEd * atrialStore(secondsOf(phase));
}

double CardiacCycle::raVolume(double phase, double raEdOverRvEd, double rvEdOverLvEd) const {
    const double strokeOverRaEd = m_p.rvStrokeRatio * m_p.ejectionFraction / (raEdOverRvEd * rvEdOverLvEd);
    return 1 + strokeOverRaEd * atrialStore(secondsOf(phase));
}

double CardiacCycle::mitralAnnulusMm(double phase) const { return m_p.mapseMm * contraction(phase); }
double CardiacCycle::tricuspidAnnulusMm(double phase) const { return m_p.tapseMm * contraction(phase); }
double CardiacCycle::wallThicknessRatio(double phase) const { return 1 + m_p.wallThickening * contraction(phase); }

double CardiacCycle::mitralOpening(double phase) const {
    const double t = secondsOf(phase);
    if (t < m_t.relaxationEndS) return 0;
    if (t < m_t.rapidFillingEndS) return smooth(2 * progress(t, m_t.relaxationEndS, m_t.rapidFillingEndS));  // open by mid-E
    if (t < m_t.atrialStartS) return 1 - (1 - kDiastasisOpening) * smooth(progress(t, m_t.rapidFillingEndS, m_t.atrialStartS));
    const double u = progress(t, m_t.atrialStartS, m_t.cycleS);
    return u < 0.5 ? kDiastasisOpening + (1 - kDiastasisOpening) * smooth(2 * u) : 1 - smooth(2 * u - 1);  // closed at the R wave
}

double CardiacCycle::aorticOpening(double phase) const {
    const double t = secondsOf(phase);
    if (t < m_t.contractionEndS || t >= m_t.ejectionEndS) return 0;
    const double u = progress(t, m_t.contractionEndS, m_t.ejectionEndS);
    return std::min(smooth(5 * u), 1 - smooth(5 * u - 4));  // open within the first fifth, closing in the last
}

} // namespace teesim::anatomy
