# `frontier-seg` is a libc-only launcher (tools/launcher.c): it runs libexec/frontier-seg next to
# itself with glibc's malloc on transparent huge pages and OpenMP waiting passively, keeping the
# user's own tunables and OpenMP settings. Checked on
# a copy of it in front of a stand-in executable that reports its environment and arguments.
source "$(dirname "$0")/lib.sh"
mkdir -p "$TMP/bin/libexec" "$TMP/bare"
cp "$FS" "$TMP/bin/frontier-seg"
cp "$FS" "$TMP/bare/frontier-seg"
cat > "$TMP/bin/libexec/frontier-seg" <<'SH'
#!/bin/sh
printf '%s|%s|' "${GLIBC_TUNABLES-unset}" "${OMP_WAIT_POLICY-unset}"; printf '%s;' "$@"
exit 7
SH
chmod +x "$TMP/bin/libexec/frontier-seg"
check() {  # check WHAT EXPECTED -- command...
  local what="$1" want="$2" got rc
  shift 3
  got=$("$@")
  rc=$?
  [[ "$got" == "$want" && $rc -eq 7 ]] && pass "$what: $got" || fail "$what: got '$got' (exit $rc), expected '$want' (exit 7)"
}
U="env -u GLIBC_TUNABLES -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT"
check "no tunables" "glibc.malloc.hugetlb=1|PASSIVE|segment;a b;c;" -- $U "$TMP/bin/frontier-seg" segment "a b" c
check "the user's tunables kept" "glibc.malloc.arena_max=2:glibc.malloc.hugetlb=1|PASSIVE|x;" -- $U GLIBC_TUNABLES=glibc.malloc.arena_max=2 "$TMP/bin/frontier-seg" x
check "the user's hugetlb wins" "glibc.malloc.hugetlb=0|PASSIVE|y;" -- $U GLIBC_TUNABLES=glibc.malloc.hugetlb=0 "$TMP/bin/frontier-seg" y
check "the user's OMP_WAIT_POLICY wins" "glibc.malloc.hugetlb=1|active|z;" -- $U OMP_WAIT_POLICY=active "$TMP/bin/frontier-seg" z
check "the user's GOMP_SPINCOUNT: no policy set" "glibc.malloc.hugetlb=1|unset|w;" -- $U GOMP_SPINCOUNT=1000 "$TMP/bin/frontier-seg" w
ln -s "$TMP/bin/frontier-seg" "$TMP/link"
check "through a symlink" "glibc.malloc.hugetlb=1|PASSIVE|--version;" -- $U "$TMP/link" --version
expect_fail 127 "$TMP/bare/libexec/frontier-seg" -- "$TMP/bare/frontier-seg" --version
# The real CLI behind the real launcher.
v=$("$FS" --version) && [[ "$v" == frontier-seg* ]] && pass "the CLI runs: $v" || fail "frontier-seg --version: '$v'"
finish
