// Decodes every tensorhap.* message of an lcm-logger file with the lcm-gen --java types (the jar lcm-spy loads):
// proves the Java types match what tensorhap-bridge publishes (same fingerprints, same layout). Run as a
// single-file program: java -cp /usr/share/java/lcm.jar:BUILD/msg/tensorhap_lcm_types.jar LogDecode.java LOG
import java.io.EOFException;
import java.util.Map;
import java.util.TreeMap;
import lcm.logging.Log;

public class LogDecode {
  public static void main(String[] args) throws Exception {
    Log log = new Log(args[0], "r");
    Map<String, Integer> n = new TreeMap<>();
    long draws = 0;
    try {
      while (true) {
        Log.Event e = log.readNext();
        switch (e.channel) {
          case "TENSORHAP_LOAD": new tensorhap.load_t(e.data); break;
          case "TENSORHAP_SURFACE_REST": new tensorhap.surface_rest_t(e.data); break;
          case "TENSORHAP_DRAW": draws += new tensorhap.draw_t(e.data).num_tools >= 0 ? 1 : 0; break;
          case "TENSORHAP_SURFACE": new tensorhap.surface_patch_t(e.data); break;
          default: continue;
        }
        n.merge(e.channel, 1, Integer::sum);
      }
    } catch (EOFException end) {
      // the end of the log
    }
    if (n.size() != 4 || draws == 0) {
      System.err.println("LogDecode: expected all four tensorhap channels, decoded " + n);
      System.exit(1);
    }
    System.out.println("java types decoded " + n);
  }
}
