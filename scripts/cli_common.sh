# cli_common.sh: the command-line checks the shell scripts of scripts/ share (the shell side of
# cli_common.py). Not a command: reproduce.sh and sweep.sh source it after defining die(), which
# prints their one-line error and exits 2, and usage(), their --help text.
#   isint V                          true for a whole number
#   check_count FLAG V LEAST         V a whole number >= LEAST, else die naming FLAG
#   check_required SCRIPT FLAG V ... die listing every FLAG with an empty V
#   check_exploit_option OPT V       the best-response options' rules
#   parse_options SCRIPT 'FLAG VAR'... -- ARGS   the flag table of a script
# Usage: bash scripts/cli_common.sh --help   (prints this text)

# True for a whole number (digits only).
isint() { [[ "$1" =~ ^[0-9]+$ ]]; }

# check_count FLAG VALUE LEAST: VALUE is a whole number >= LEAST (0 or 1), else die naming FLAG.
check_count() {
  if isint "$2" && (( $2 >= $3 )); then return 0; fi
  if (( $3 >= 1 )); then die "$1 must be a positive integer, got '$2'"; fi
  die "$1 must be a non-negative integer, got '$2'"
}

# check_required SCRIPT FLAG VALUE [FLAG VALUE ...]: die listing every FLAG whose VALUE is empty.
check_required() {
  local script="$1" missing=()
  shift
  while (( $# >= 2 )); do
    [[ -n "$2" ]] || missing+=("$1")
    shift 2
  done
  (( ${#missing[@]} == 0 )) || die "missing the required option(s) ${missing[*]} (see $script --help)"
}

# check_exploit_option OPT VALUE: the best-response options (reproduce.sh's, which sweep.sh passes
# on): --exploit-steps, --exploit-seeds, --exploit-seed, --exploit-config, --exploit-sides.
check_exploit_option() {
  case "$1" in
    --exploit-steps|--exploit-seed) check_count "$1" "$2" 0 ;;
    --exploit-seeds) check_count "$1" "$2" 1 ;;
    --exploit-config) [[ -f "$2" ]] || die "--exploit-config: file '$2' not found" ;;
    --exploit-sides)
      case "$2" in observer|target|observer,target|target,observer) ;;
        *) die "--exploit-sides must be observer, target or observer,target, got '$2'" ;; esac ;;
  esac
}

# parse_options SCRIPT 'FLAG VAR' ... -- ARG ...: each FLAG takes the next ARG as its value, which
# goes into the variable VAR (VAR written @NAME: FLAG and value are appended to the array NAME, to
# be passed on). -h/--help calls usage() and exits 0. A FLAG without a value, or an argument that
# is no FLAG, dies naming it.
parse_options() {
  local script="$1" spec target
  shift
  local -A var_of=()
  while [[ $# -gt 0 && "$1" != -- ]]; do
    spec="$1"
    var_of["${spec%% *}"]="${spec#* }"
    shift
  done
  shift  # the --
  while [[ $# -gt 0 ]]; do
    case "$1" in -h|--help) usage; exit 0 ;; esac
    target="${var_of[$1]:-}"
    [[ -n "$target" ]] || die "unknown argument '$1' (see $script --help)"
    [[ $# -ge 2 ]] || die "$1 needs a value (see $script --help)"
    if [[ "$target" == @* ]]; then
      local -n list="${target#@}"
      list+=("$1" "$2")
      unset -n list
    else
      printf -v "$target" '%s' "$2"
    fi
    shift 2
  done
}

# Run rather than sourced: --help prints the comment above; anything else is an error.
if [[ "${BASH_SOURCE[0]}" == "$0" ]]; then
  case "${1:-}" in
    -h|--help) sed -n '1,/^# Usage:/s/^# \{0,1\}//p' "$0"; exit 0 ;;
    *) echo "cli_common.sh: error: not a command: scripts source it (see cli_common.sh --help)" >&2
       exit 2 ;;
  esac
fi
