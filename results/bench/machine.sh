# Sourced by the bench scripts: `machine_slug` names this machine in a record's folder
# (results/bench/runs/STAMP-SLUG/): the CPU family and the core count, e.g. epyc-2c.
machine_slug() {
  local m
  m=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2)
  case "$m" in
    *EPYC*) s=epyc ;;
    *Xeon*2.00GHz*) s=xeon-2ghz ;;
    *Xeon*) s=xeon ;;
    *) s=$(echo "$m" | tr -cs 'A-Za-z0-9' '-' | tr 'A-Z' 'a-z' | sed 's/^-//; s/-$//' | cut -c1-24) ;;
  esac
  echo "$s-$(nproc)c"
}
