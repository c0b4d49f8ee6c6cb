#pragma once
// The cardiac cycle of a patient (for anatomy version 3, the beating heart): the heart rate, the
// phase φ in [0, 1) from end-diastole (the R wave), the cycle's stages and timing, and the
// time–volume curves the heart's motion follows. The static label map is end-diastole: its
// chamber volumes are the end-diastolic ones, and every curve here is relative to them.
//
// Timing at 70 bpm (docs/ARCHITECTURE.md §3): isovolumic contraction 0.05 s; ejection to 37 % of
// the cycle (0.317 s), shortening by kEjectionEndSlopeSPerBpm per bpm above 70 (the ejection time
// shortens far less than diastole does); isovolumic relaxation 0.08 s; rapid filling (E) up to
// 0.15 s; diastasis; atrial contraction (A) over the last 0.12 s (at most 15 % of the cycle).
// Volumes move smoothly (zero rate at every stage boundary), so a loop has no jump and no kink.

#include "common/json_util.h"
#include "common/settings.h"

#include <cstdint>

#include <string>

namespace teesim::anatomy {

enum class CardiacStage { IsovolumicContraction, Ejection, IsovolumicRelaxation, RapidFilling, Diastasis, AtrialContraction };
const char* toString(CardiacStage s);

// A patient's cardiac parameters (the cohort draws them per patient: cohortCardiacParameters).
struct CardiacParameters {
    double heartRateBpm = 70;
    double ejectionFraction = 0.62;   // the LV's: stroke volume over end-diastolic volume
    double mapseMm = 14;              // mitral annular plane systolic excursion (towards the apex)
    double tapseMm = 21;              // tricuspid annular plane systolic excursion
    double wallThickening = 0.45;     // the myocardium's systolic thickening, a fraction of its diastolic thickness
    double rvStrokeRatio = 1.0;       // the RV's stroke volume over the LV's
    static const settings::Table<CardiacParameters>& fields();
    Json toJson() const;
    static CardiacParameters fromJson(const Json& j, const std::string& context);
    void validate(const std::string& context = "cardiac parameters") const;
};

// The cohort's per-patient draw: heart rate 55–95 bpm, EF 55–70 %, MAPSE 12–16 mm, TAPSE
// 18–25 mm, thickening 30–60 %, RV stroke volume the LV's ± 5 %. Deterministic in the seed.
CardiacParameters cohortCardiacParameters(uint64_t patientSeed);

// When each stage ends, in seconds from the R wave, at a heart rate.
struct CardiacTiming {
    double cycleS = 0;
    double contractionEndS = 0;  // isovolumic contraction ends: the aortic valve opens
    double ejectionEndS = 0;     // end-systole: the aortic valve closes
    double relaxationEndS = 0;   // the mitral valve opens
    double rapidFillingEndS = 0;
    double atrialStartS = 0;     // atrial contraction starts (and ends at the next R wave)
};
CardiacTiming cardiacTiming(double heartRateBpm);

inline constexpr double kContractionS = 0.05;           // isovolumic contraction
inline constexpr double kEjectionEndAt70S = 0.317;      // 37 % of the 0.857 s cycle at 70 bpm
inline constexpr double kEjectionEndSlopeSPerBpm = 0.0016;
inline constexpr double kRelaxationS = 0.08;            // isovolumic relaxation
inline constexpr double kRapidFillingMaxS = 0.15;
inline constexpr double kAtrialS = 0.12;                // atrial contraction at rest
inline constexpr double kAtrialMaxCycleShare = 0.15;
inline constexpr double kRapidFillingShare = 0.65;      // of the stroke volume, filled in E
inline constexpr double kDiastasisShare = 0.10;         // in diastasis; the rest (a quarter) in A
inline constexpr double kAtrialReservoirShare = 0.45;   // of the stroke volume, stored by the atria in ventricular systole
inline constexpr double kPassiveEmptyingShare = 0.60;   // of that reservoir, passed on in E
inline constexpr double kDiastasisRefillShare = 0.05;   // of it, refilled from the veins in diastasis

class CardiacCycle {
public:
    explicit CardiacCycle(const CardiacParameters& p = {});
    const CardiacParameters& parameters() const { return m_p; }
    const CardiacTiming& timing() const { return m_t; }
    double cycleS() const { return m_t.cycleS; }
    // The phase at a time from an R wave (wraps), and the time of a phase in the cycle.
    double phaseAt(double seconds) const;
    double secondsOf(double phase) const;
    CardiacStage stage(double phase) const;
    // A phase as a user writes it: "ed" (0), "es" (the end of ejection) or a number in [0, 1).
    // Throws teesim::Error naming the text otherwise.
    double phaseOfText(const std::string& text) const;

    // Volumes over their end-diastolic values (1 at φ = 0). The LV falls to 1 − EF at
    // end-systole and stays through isovolumic relaxation; the RV ejects rvStrokeRatio times the
    // LV's stroke volume. The atria are reciprocal: they store kAtrialReservoirShare of their
    // ventricle's stroke volume while it ejects (largest when the atrioventricular valve opens),
    // pass kPassiveEmptyingShare of that on in E, refill a little in diastasis, and the atrial
    // kick empties them to their end-diastolic volume at the R wave (the veins' inflow is what
    // keeps the balance: it is positive throughout and one stroke volume per cycle).
    // `laEdOverLvEd`: the LA's end-diastolic volume over the LV's (the patient's own).
    double lvVolume(double phase) const;
    double rvVolume(double phase, double rvEdOverLvEd) const;
    double laVolume(double phase, double laEdOverLvEd) const;
    double raVolume(double phase, double raEdOverRvEd, double rvEdOverLvEd) const;
    // Systolic progress in [0, 1]: 0 at end-diastole, 1 at end-systole (the LV's ejected share).
    double contraction(double phase) const;
    // The mitral and tricuspid annuli's displacement towards the apex, mm (MAPSE, TAPSE at end-systole).
    double mitralAnnulusMm(double phase) const;
    double tricuspidAnnulusMm(double phase) const;
    // The myocardium's thickness over its end-diastolic thickness.
    double wallThicknessRatio(double phase) const;
    // Valve opening in [0, 1] (0 closed, 1 fully open): the atrioventricular valves in E and A
    // (partly closed in diastasis), the semilunar valves in ejection only.
    double mitralOpening(double phase) const;
    double aorticOpening(double phase) const;

private:
    double filledShare(double t) const;  // of the stroke volume refilled by time t (0 before the mitral valve opens)
    double atrialStore(double t) const;  // the atria's volume above end-diastole, in stroke volumes
    CardiacParameters m_p;
    CardiacTiming m_t;
};

} // namespace teesim::anatomy
