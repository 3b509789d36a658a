# cli_test_lib.sh — the preamble the CLI tests share. Source it after JWM=$1 and SRC=$2:
#   . "$SRC/tests/cli/cli_test_lib.sh" <name>
# It sets PY (Debian's python3, which has h5py, torch and matplotlib), Open MPI as root and one-thread OpenMP with
# the passive wait policy (ranks oversubscribe the cores), T (a temporary directory, removed at exit unless
# JWM_TEST_KEEP is set), fails (the failure count), fail() and ok(). CLI_CLEANUP is a command the exit trap runs
# first (stop background jobs or daemons). need_mpirun fails the test at once when mpirun is missing.
PY=/usr/bin/python3
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 OMP_WAIT_POLICY=passive
T=$(mktemp -d "/tmp/jwm_test_${1:-cli}.XXXXXX")
CLI_CLEANUP=""
trap 'eval "$CLI_CLEANUP"; [ -n "${JWM_TEST_KEEP:-}" ] || rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
ok() { echo "ok: $*"; }
need_mpirun() { command -v mpirun > /dev/null || { echo "FAIL: mpirun missing (apt-get install openmpi-bin)"; exit 1; }; }
