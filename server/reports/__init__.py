"""Reports: run reports (Table 3, spectra, estimates, safety events), campaign reports, channel exports."""
