# Shared helpers for the CLI tests: `expect_fail CODE PATTERN -- cmd...` runs cmd, checks its exit
# code and that stderr mentions PATTERN.
set -u
FS="$1"
SRC="$2"
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
fails=0
pass() { echo "ok: $*"; }
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
expect_fail() {
  local code="$1" pattern="$2"
  shift 3
  local err rc
  err=$("$@" 2>&1 >/dev/null)
  rc=$?
  if [[ $rc -ne $code ]]; then fail "$* -> exit $rc, expected $code ($err)"; return; fi
  if ! grep -qF -- "$pattern" <<<"$err"; then fail "$* -> message lacks '$pattern': $err"; return; fi
  pass "$* -> $rc: $err"
}
no_temp_files() {
  if find "$1" -name '*.tmp.*' | grep -q .; then fail "temporary files left in $1"; else pass "no temporary files in $1"; fi
}
finish() {
  if [[ $fails -ne 0 ]]; then echo "$fails failed"; exit 1; fi
  echo "all passed"
}
