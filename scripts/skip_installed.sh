#!/usr/bin/env bash
# Usage: scripts/skip_installed.sh [ROOT]   (scripts/env.sh runs it before every build)
#
# Interface packages this workspace builds only because no wheel has them (src/control_msgs):
# where the environment already has one (a ROS install, or a wheel in the venv, found as
# ament_index finds packages: share/ament_index/resource_index/packages/<name> under an
# AMENT_PREFIX_PATH entry outside ROOT/install), colcon skips ours (ROOT/src/<name>/COLCON_IGNORE)
# and a copy built here earlier is removed from install/ and build/, so that the installed
# one is the only one found. Where none is installed, the COLCON_IGNORE goes again.
# Prints one line on stderr whenever it changes something.
root="$(cd "${1:-$(dirname "${BASH_SOURCE[0]}")/..}" && pwd)"
for pkg in control_msgs; do
  src="$root/src/$pkg"
  [ -d "$src" ] || continue
  found=""
  IFS=: read -r -a prefixes <<< "${AMENT_PREFIX_PATH:-}"
  for p in "${prefixes[@]}"; do
    [ -n "$p" ] || continue
    case "$(cd "$p" 2>/dev/null && pwd)/" in "$root/install/"*) continue ;; esac
    if [ -e "$p/share/ament_index/resource_index/packages/$pkg" ]; then found="$p"; break; fi
  done
  if [ -n "$found" ]; then
    if [ ! -e "$src/COLCON_IGNORE" ]; then
      echo "# $pkg is installed in $found: not built here (src/$pkg/COLCON_IGNORE)" > "$src/COLCON_IGNORE"
      echo "skip_installed: $pkg found in $found; colcon skips src/$pkg" >&2
    fi
    if [ -e "$root/install/$pkg" ] || [ -e "$root/build/$pkg" ]; then
      rm -rf "${root:?}/install/$pkg" "${root:?}/build/$pkg"
      echo "skip_installed: removed the $pkg built here earlier (install/, build/)" >&2
    fi
  elif [ -e "$src/COLCON_IGNORE" ]; then
    rm -f "$src/COLCON_IGNORE"
    echo "skip_installed: no $pkg installed; colcon builds src/$pkg" >&2
  fi
done
exit 0
