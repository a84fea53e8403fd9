#pragma once
// Internal to reports/, for figures.cpp only (include it last): PLplot's names redirected to the
// library loaded on first use (plplot_api.h), so the drawing code reads as PLplot's own API.

#include "reports/plplot_api.h"

// The names figures.cpp uses, redirected to the loaded functions.
#undef pladv
#undef plbox
#undef plbox3
#undef plcol0
#undef plend1
#undef plfontld
#undef plinit
#undef pllab
#undef pllegend
#undef plline
#undef plline3
#undef pllsty
#undef plmtex
#undef plscmap0
#undef plsdev
#undef plspage
#undef plssub
#undef plstring
#undef plvpor
#undef plw3d
#undef plwidth
#undef plwind
#define pladv ::ccs::reports_detail::plplot().c_pladv
#define plbox ::ccs::reports_detail::plplot().c_plbox
#define plbox3 ::ccs::reports_detail::plplot().c_plbox3
#define plcol0 ::ccs::reports_detail::plplot().c_plcol0
#define plend1 ::ccs::reports_detail::plplot().c_plend1
#define plfontld ::ccs::reports_detail::plplot().c_plfontld
#define plinit ::ccs::reports_detail::plplot().c_plinit
#define pllab ::ccs::reports_detail::plplot().c_pllab
#define pllegend ::ccs::reports_detail::plplot().c_pllegend
#define plline ::ccs::reports_detail::plplot().c_plline
#define plline3 ::ccs::reports_detail::plplot().c_plline3
#define pllsty ::ccs::reports_detail::plplot().c_pllsty
#define plmtex ::ccs::reports_detail::plplot().c_plmtex
#define plscmap0 ::ccs::reports_detail::plplot().c_plscmap0
#define plsdev ::ccs::reports_detail::plplot().c_plsdev
#define plspage ::ccs::reports_detail::plplot().c_plspage
#define plssub ::ccs::reports_detail::plplot().c_plssub
#define plstring ::ccs::reports_detail::plplot().c_plstring
#define plvpor ::ccs::reports_detail::plplot().c_plvpor
#define plw3d ::ccs::reports_detail::plplot().c_plw3d
#define plwidth ::ccs::reports_detail::plplot().c_plwidth
#define plwind ::ccs::reports_detail::plplot().c_plwind
#define plsabort ::ccs::reports_detail::plplot().plsabort
#define plsexit ::ccs::reports_detail::plplot().plsexit
#define plsfile ::ccs::reports_detail::plplot().plsfile
