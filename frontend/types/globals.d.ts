// What the console's pages find on `window` besides the DOM: uPlot (loaded by a <script> before the modules) and
// the live view's counters, which the browser tests read.
declare const uPlot: any;

interface Window {
  sonospineLive?: any;
}
