"""Pure control laws, no FMI: each keeps the law contract of fmu_base.slave."""
