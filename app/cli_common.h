#pragma once
// What tee-cli's subcommands share: the patient options, probe states as text and JSON, the
// OpenMP wait policy of the commands that run libtorch, and Ctrl-C.

#include "anatomy/cardiac_cycle.h"
#include "anatomy/patient.h"
#include "anatomy/segmentation_import.h"
#include "cli_args.h"
#include "common/json_util.h"
#include "probe/kinematics.h"
#include "probe/probe_state.h"

#include <csignal>
#include <set>
#include <string>

namespace teesim::app {

// The commands that run libtorch start themselves again with OMP_WAIT_POLICY=PASSIVE unless the
// user chose a policy (libgomp's spinning threads take the cores a shared machine's other
// processes need). `command`: the subcommand.
void execWithPassiveOmpWait(char** argv, const std::string& command);
// The OpenMP wait policy this process runs with, for the commands' first lines.
std::string ompWaitPolicyDescription();

// The patient options' usage lines, and a usage text with them put in its "%s".
extern const char* const kPatientOptions;
std::string withPatientOptions(const char* usage);
// A command's option names with the patient options added.
std::set<std::string> withPatientOptionNames(std::set<std::string> names);

struct LoadedPatient {
    anatomy::PatientPtr patient;
    std::string source;
    anatomy::ImportedSegmentation imported;  // for --nifti: where each structure came from (volume moved out)
    anatomy::CardiacParameters cardiac;       // a cohort patient's heart; an imported one's the defaults
};
// The patient the options name: a cohort's (--cohort, --patient) or an imported one (--nifti).
LoadedPatient loadPatient(const Args& args);

// --state "advance,rotation,omniplane,anteflex,lateral".
probe::ProbeState parseState(const std::string& text);
Json stateJson(const probe::ProbeState& s);
Json planeJson(const probe::ImagePlane& p);

// Set by Ctrl-C: the long commands (train, bench) stop at their next boundary.
extern volatile std::sig_atomic_t g_stop;

} // namespace teesim::app
