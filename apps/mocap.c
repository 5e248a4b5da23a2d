/* mocap.c: placeholder dispatcher. */
int main(void) { return 0; }
