#!/usr/bin/env bash
# The .deb, end to end, without touching this machine's system: cpack -G DEB on the built tree, the control
# fields and file list, then dpkg --root into a scratch root (its own dpkg database; maintainer scripts run
# chrootless with DPKG_ROOT set, so systemd-sysusers and systemd-tmpfiles work inside the root), the layout, the user
# and group, the installed tensorhap-build building the demo bank and the installed tensorhapd --check-config on the
# installed configuration (and refusing a broken one), an edited conffile kept across a reinstall, and purge.
#   package.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1 src=$2
for c in cpack dpkg dpkg-deb dpkg-shlibdeps systemd-sysusers; do
  command -v "$c" >/dev/null || { echo "SKIP: no $c"; exit 77; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
bad() { echo "FAIL: $*"; fail=1; }
host_passwd=$(sha256sum /etc/passwd /etc/group)

t0=$(date +%s.%N)
(cd "$build" && cpack -G DEB -B "$tmp/cpack" > "$tmp/cpack.log" 2>&1) || { cat "$tmp/cpack.log"; exit 1; }
t1=$(date +%s.%N)
deb=$(ls "$tmp"/cpack/tensorhap_*.deb)
echo "cpack: $(basename "$deb") ($(du -k "$deb" | cut -f1) kB) in $(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b-a}') s"

# Control fields: shlibdeps found the shared libraries; explicit dependencies; conffiles; maintainer scripts.
dpkg-deb -f "$deb" Package Version Architecture Depends > "$tmp/control"
cat "$tmp/control"
depends=$(dpkg-deb -f "$deb" Depends)
for d in libcholmod libc6 libstdc++6 liblcm libwebsockets iproute2 "systemd | adduser"; do
  grep -q "$d" <<< "$depends" || bad "Depends lacks $d"
done
dpkg-deb -e "$deb" "$tmp/control.d"
for s in postinst prerm postrm conffiles; do [ -f "$tmp/control.d/$s" ] || bad "no $s in the control archive"; done
for s in postinst prerm postrm; do [ -x "$tmp/control.d/$s" ] || bad "$s not executable"; done
diff <(sort "$tmp/control.d/conffiles") <(printf '/etc/tensorhap/rig.toml\n/etc/tensorhap/tensorhap.env\n') ||
  bad "conffiles"
grep -Eq '^[[:space:]]*(systemctl|deb-systemd-invoke|deb-systemd-helper)[[:space:]]+(enable|start|restart)' \
  "$tmp/control.d/postinst" &&
  bad "postinst enables or starts a unit"
dpkg-deb -c "$deb" | awk '{print $6}' | sed 's|^\./|/|' > "$tmp/files"
# Only /usr and /etc (state directories are made by systemd-tmpfiles, not shipped), nothing under /usr/local.
outside=$(grep -Ev '^/$|^/(usr|etc)(/|$)' "$tmp/files" || true)
[ -z "$outside" ] || bad "files outside /usr and /etc: $outside"
grep -q '^/usr/local' "$tmp/files" && bad "files under /usr/local"
grep -Eq '\.a$|^/usr/include|^/usr/lib/cmake' "$tmp/files" && bad "development files in the runtime package"

# `cmake --install --prefix /usr` into a DESTDIR lays out the same files as the package, plus the development files
# the package leaves out.
DESTDIR=$tmp/destdir cmake --install "$build" --prefix /usr > "$tmp/install.log" 2>&1 || { cat "$tmp/install.log"; bad "cmake --install"; }
(cd "$tmp/destdir" && find . ! -type d | sed 's|^\.||' | grep -Ev '\.a$|^/usr/include/|^/usr/lib/cmake/' | sort) > "$tmp/installed"
grep -v '/$' "$tmp/files" | sort > "$tmp/packaged"
diff "$tmp/installed" "$tmp/packaged" > "$tmp/layout.diff" || { head -20 "$tmp/layout.diff"; bad "cmake --install and the .deb differ"; }
echo "cmake --install: $(wc -l < "$tmp/installed") files, the same as the package's"

# A scratch root with an empty dpkg database.
r=$tmp/root
mkdir -p "$r/var/lib/dpkg/info" "$r/var/lib/dpkg/updates" "$r/var/lib/dpkg/triggers" "$r/etc" "$r/var/log"
touch "$r/var/lib/dpkg/status" "$r/var/lib/dpkg/available"
dpkgr() { dpkg --root="$r" --log="$tmp/dpkg.log" --force-script-chrootless --force-depends "$@"; }
dpkgr -i "$deb" > "$tmp/dpkg-i.log" 2>&1 || { cat "$tmp/dpkg-i.log"; bad "dpkg --root -i"; }
dpkg --root="$r" -s tensorhap | grep -q "^Status: install ok installed" || bad "not installed ok"

# Layout.
for f in /usr/bin/tensorhapd /usr/bin/tensorhap-bridge /usr/bin/tensorhap-viz /usr/bin/tensorhap-build \
         /usr/lib/systemd/system/tensorhapd.service /usr/lib/systemd/system/tensorhap-bridge.service \
         /usr/lib/systemd/system/tensorhap-viz.service /usr/lib/systemd/system/tensorhap-bank.service \
         /usr/lib/systemd/system/tensorhap.target "/usr/lib/systemd/system/tensorhap-can@.service" \
         /usr/lib/tmpfiles.d/tensorhap.conf /usr/lib/sysusers.d/tensorhap.conf /usr/lib/udev/rules.d/60-tensorhap.rules \
         /etc/tensorhap/rig.toml /etc/tensorhap/tensorhap.env /usr/share/tensorhap/config/scenes/liver.toml \
         /usr/share/tensorhap/config/meshes/liver.msh /usr/share/tensorhap/www/index.html \
         /usr/share/tensorhap/systemd/80-tensorhap-can0.network /usr/share/doc/tensorhap/operations.md; do
  [ -e "$r$f" ] || bad "$f missing"
done
grep -q "^ExecStart=/usr/bin/tensorhapd --config \${TENSORHAP_RIG} " "$r/usr/lib/systemd/system/tensorhapd.service" ||
  bad "tensorhapd.service ExecStart does not name /usr/bin/tensorhapd"
grep -q "^EnvironmentFile=/etc/tensorhap/tensorhap.env$" "$r/usr/lib/systemd/system/tensorhapd.service" ||
  bad "EnvironmentFile is not /etc/tensorhap/tensorhap.env"
grep -q "^TENSORHAP_SCENE=/usr/share/tensorhap/config/scenes/liver.toml$" "$r/etc/tensorhap/tensorhap.env" || bad "env"
grep -q "/usr/local" "$r/usr/lib/systemd/system/"*.service "$r/etc/tensorhap/tensorhap.env" && bad "a /usr/local path"

# The maintainer script's work, inside the root only.
grep -q '^tensorhap:x:[0-9]*:[0-9]*:.*:/var/lib/tensorhap:/usr/sbin/nologin$' "$r/etc/passwd" || bad "no tensorhap user"
grep -q '^tensorhap:x:' "$r/etc/group" || bad "no tensorhap group"
uid=$(awk -F: '$1 == "tensorhap" {print $3}' "$r/etc/passwd")
[ -n "$uid" ] && [ "$uid" -lt 1000 ] || bad "tensorhap uid '$uid' is not a system uid"
for d in /var/lib/tensorhap /var/lib/tensorhap/banks /var/lib/tensorhap/session; do
  [ -d "$r$d" ] || bad "$d not created"
  [ "$(stat -c %u "$r$d" 2>/dev/null)" = "$uid" ] || bad "$d not owned by tensorhap"
done
[ "$(sha256sum /etc/passwd /etc/group)" = "$host_passwd" ] || bad "the host's /etc/passwd or /etc/group changed"

# The installed programs on the installed configuration: build the demo bank, then tensorhapd --check-config.
# (The env file's paths are the rig PC's; here they are taken under the scratch root.)
scene=$r/usr/share/tensorhap/config/scenes/liver.toml
bankf=$r/var/lib/tensorhap/banks/liver.bank
"$r/usr/bin/tensorhap-build" build "$scene" -o "$bankf" > "$tmp/build.log" || { cat "$tmp/build.log"; bad "bank build"; }
if "$r/usr/bin/tensorhapd" --config "$r/etc/tensorhap/rig.toml" --scene "$scene" --bank "$bankf" --check-config \
     > "$tmp/check.out" 2>&1; then
  cat "$tmp/check.out"
  grep -q "config, scene tools and bank are valid" "$tmp/check.out" || bad "check-config message"
else
  cat "$tmp/check.out"; bad "installed tensorhapd --check-config failed on the installed configuration"
fi
sed 's/^rate_hz = 1000.0/rate_hz = -5.0/' "$r/etc/tensorhap/rig.toml" > "$tmp/bad.toml"
if "$r/usr/bin/tensorhapd" --config "$tmp/bad.toml" --scene "$scene" --bank "$bankf" --check-config 2> "$tmp/bad.err"; then
  bad "--check-config accepted rate_hz = -5"
else
  echo "refused: $(cat "$tmp/bad.err")"
  [ "$(wc -l < "$tmp/bad.err")" = 1 ] || bad "the refusal is not one line"
  grep -q "bad.toml" "$tmp/bad.err" && grep -q "rate_hz" "$tmp/bad.err" || bad "the refusal names neither file nor key"
fi

# Upgrade (a reinstall): an edited conffile is kept, an unedited one follows the package.
echo "# edited on the rig PC" >> "$r/etc/tensorhap/rig.toml"
dpkgr -i "$deb" > "$tmp/dpkg-i2.log" 2>&1 < /dev/null || { cat "$tmp/dpkg-i2.log"; bad "reinstall"; }
tail -1 "$r/etc/tensorhap/rig.toml" | grep -q "edited on the rig PC" || bad "the edited rig.toml was replaced"
[ -f "$bankf" ] || bad "the bank disappeared on reinstall"

# Remove keeps the conffiles, purge removes them and the state.
dpkgr -r tensorhap > "$tmp/dpkg-r.log" 2>&1 || { cat "$tmp/dpkg-r.log"; bad "remove"; }
[ ! -e "$r/usr/bin/tensorhapd" ] || bad "remove left /usr/bin/tensorhapd"
[ -f "$r/etc/tensorhap/rig.toml" ] || bad "remove deleted the configuration"
dpkgr -P tensorhap > "$tmp/dpkg-p.log" 2>&1 || { cat "$tmp/dpkg-p.log"; bad "purge"; }
[ ! -e "$r/etc/tensorhap" ] && [ ! -e "$r/var/lib/tensorhap" ] || bad "purge left /etc/tensorhap or /var/lib/tensorhap"
[ "$(sha256sum /etc/passwd /etc/group)" = "$host_passwd" ] || bad "the host's /etc/passwd or /etc/group changed"
[ "$fail" = 0 ] && echo "deploy package: all checks passed"
exit "$fail"
